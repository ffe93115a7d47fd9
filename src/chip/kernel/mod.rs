//! The clocked machinery every unit shares: bounded FIFOs and the link
//! table that declares them, the unit interface, the states and storage a
//! unit records, the arbiter, the latency recorders, and the kernels'
//! rules for which unit ticks when. It knows no particular unit.

pub mod answers;
pub mod arbiter;
pub mod fifo;
pub mod flow;
pub mod latency;
pub mod links;
pub mod memory_probe;
pub mod ring;
pub mod scheduler;
pub mod state;
pub mod storage;
pub mod unit;
