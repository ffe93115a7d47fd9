//! The links of the system, declared once: the host's links to each chip,
//! and each chip's links between its units and its memory channels.
//!
//! Every unit link is one line of [`unit_links!`]: its name, its message
//! type, its writer and its reader. From that line come the typed field of
//! [`ChipLinks`] the two units use, the FIFO's name in the trace and the
//! report, its place in [`ChipLinks::views`] (which the deadlock message,
//! the trace, the report and the invariants iterate), and the entry of
//! [`UNIT_LINKS`] from which the wiring takes each FIFO's ends (the event
//! kernel's flags and the units' wake-up sets). A unit link is added here
//! and used in the two units' code, nothing else.

use crate::chip::kernel::answers::AnswerQueue;
use crate::chip::kernel::fifo::{Fifo, FifoView};
use crate::chip::messages::*;

/// A chip's units by their place in its tick order (the L2, when there is
/// one, comes before the DRAM, which is last).
pub mod place {
    pub const CONTROLLER: usize = 0;
    pub const RAY_CASTER: usize = 1;
    pub const GATHERER: usize = 2;
    pub const RAY_CACHE: usize = 3;
    pub const PHOTON_CACHE: usize = 4;
    pub const L2: usize = 5;
}

/// An index into a chip's memory channels ([`ChipLinks::mem_requests`] and
/// [`ChipLinks::mem_responses`]).
pub type Channel = usize;

/// Every FIFO of the system: the host's links to each chip and each chip's
/// own. Units name the FIFOs they use by field or by [`Channel`].
pub struct Links {
    /// Host -> chip and chip -> host, one per chip.
    pub assign: Vec<Fifo<TileAssignment>>,
    pub finished: Vec<Fifo<FinishedTile>>,
    pub chips: Vec<ChipLinks>,
    /// Set by the host each cycle: tiles remain to be handed out.
    pub tiles_coming: bool,
}

impl Links {
    /// One chip's links of `depth` messages each, without a width, with
    /// `channels` memory channels; the host link holds `depth` tiles. For
    /// tests that wire one unit to mock neighbours.
    pub fn single_chip(depth: u32, channels: usize) -> Links {
        Links::single_chip_with_width(depth, 0, channels)
    }

    /// [`Links::single_chip`] with unit links `width` bytes per cycle wide.
    pub fn single_chip_with_width(depth: u32, width: u32, channels: usize) -> Links {
        let names = ["mem_requests", "mem_responses"];
        Links {
            assign: vec![Fifo::new("tile_assignments", depth)],
            finished: vec![Fifo::new("finished_tiles", depth)],
            chips: vec![ChipLinks::new(
                depth,
                width,
                (0..channels).map(|_| Fifo::new(names[0], depth)).collect(),
                (0..channels).map(|_| Fifo::new(names[1], depth)).collect(),
            )],
            tiles_coming: true,
        }
    }

    /// Chip `c` has work in flight or coming (the line between starved and idle).
    pub fn chip_active(&self, c: usize) -> bool {
        self.chips[c].tiles_in_flight > 0 || !self.assign[c].is_empty() || self.tiles_coming
    }

    /// The first cycle after `now` in which a message still crossing a
    /// link arrives (see [`Fifo::arrival_after`]): the system must tick it.
    pub fn next_arrival(&self, now: u64) -> Option<u64> {
        let host = self
            .assign
            .iter()
            .map(|f| f.arrival_after(now))
            .chain(self.finished.iter().map(|f| f.arrival_after(now)));
        let chips = self
            .chips
            .iter()
            .flat_map(|c| c.views().map(move |f| f.arrival_after(now)));
        host.chain(chips).flatten().min()
    }
}

/// Declares a chip's unit links: `name: Message = WRITER -> READER`, by
/// [`place`], in the order of [`ChipLinks::views`].
macro_rules! unit_links {
    ($($(#[$doc:meta])* $name:ident: $message:ty = $writer:ident -> $reader:ident,)*) => {
        /// The links of one chip.
        pub struct ChipLinks {
            $($(#[$doc])* pub $name: Fifo<$message>,)*
            /// Memory channels, a request FIFO and a response FIFO each,
            /// indexed by [`Channel`]; the wiring decides who sits at
            /// either end.
            pub mem_requests: Vec<Fifo<MemRequest>>,
            pub mem_responses: Vec<Fifo<MemResponse>>,
            /// Per channel: the fused answer path standing for its response
            /// FIFO (a first-level cache's answers to its engine, in the
            /// event kernel; see [`crate::chip::kernel::answers`]). That channel's
            /// `mem_responses` FIFO then stays empty and unseen.
            pub answers: Vec<Option<AnswerQueue>>,
            /// Set by the controller each cycle: tiles in its records.
            pub tiles_in_flight: usize,
        }

        /// The unit links in [`ChipLinks::views`] order: the name, the
        /// writer and the reader, by [`place`]. The event kernel flags the
        /// reader on a push and the writer on a pop from a full link.
        pub const UNIT_LINKS: [(&str, usize, usize); UNIT_LINK_COUNT] =
            [$((stringify!($name), place::$writer, place::$reader)),*];

        /// The links between a chip's units (before its memory channels in
        /// [`ChipLinks::views`]).
        pub const UNIT_LINK_COUNT: usize = [$(stringify!($name)),*].len();

        /// Each unit link's place in [`ChipLinks::views`].
        #[allow(non_upper_case_globals)]
        mod link_place {
            #[allow(non_camel_case_types, dead_code)]
            enum Place { $($name),* }
            $(pub const $name: usize = Place::$name as usize;)*
        }

        impl ChipLinks {
            /// A chip's unit links of `depth` messages each, `width` bytes
            /// per cycle wide (0 = no width), and its memory channels
            /// (which keep theirs: the caches' ports and the DRAM bus are
            /// their bandwidth).
            pub fn new(
                depth: u32,
                width: u32,
                mem_requests: Vec<Fifo<MemRequest>>,
                mem_responses: Vec<Fifo<MemResponse>>,
            ) -> Self {
                ChipLinks {
                    $($name: Fifo::new(stringify!($name), depth).with_width(width),)*
                    answers: (0..mem_responses.len()).map(|_| None).collect(),
                    mem_requests,
                    mem_responses,
                    tiles_in_flight: 0,
                }
            }

            /// The unit links in [`ChipLinks::views`] order (then the
            /// channels), to wire.
            pub fn views_mut(&mut self) -> impl Iterator<Item = &mut dyn FifoView> {
                let links: [&mut dyn FifoView; UNIT_LINK_COUNT] = [$(&mut self.$name),*];
                let memory = self
                    .mem_requests
                    .iter_mut()
                    .zip(self.mem_responses.iter_mut().zip(self.answers.iter_mut()))
                    .flat_map(|(q, (r, a))| {
                        let r: &mut dyn FifoView = match a {
                            Some(a) => a,
                            None => r,
                        };
                        [q as &mut dyn FifoView, r]
                    });
                links.into_iter().chain(memory)
            }

            /// Every FIFO of the chip: the unit links, then each memory
            /// channel's requests and responses in channel order.
            pub fn views(&self) -> impl Iterator<Item = &dyn FifoView> {
                let links: [&dyn FifoView; UNIT_LINK_COUNT] = [$(&self.$name),*];
                let memory = self
                    .mem_requests
                    .iter()
                    .enumerate()
                    .flat_map(|(c, q)| [q as &dyn FifoView, self.responses(c)]);
                links.into_iter().chain(memory)
            }

            /// The FIFO at place `k` of [`ChipLinks::views`].
            pub fn view(&self, k: usize) -> &dyn FifoView {
                match k {
                    $(link_place::$name => &self.$name,)*
                    k if (k - UNIT_LINK_COUNT).is_multiple_of(2) => {
                        &self.mem_requests[(k - UNIT_LINK_COUNT) / 2]
                    }
                    k => self.responses((k - UNIT_LINK_COUNT) / 2),
                }
            }

            /// [`FifoView::arrival_after`] of the FIFO at place `k` of
            /// [`ChipLinks::views`], without the dynamic call (the event
            /// kernel asks it of every link of a unit that goes to sleep).
            #[inline]
            pub fn arrival_after(&self, k: usize, now: u64) -> Option<u64> {
                match k {
                    $(link_place::$name => self.$name.arrival_after(now),)*
                    k => {
                        let c = (k - UNIT_LINK_COUNT) / 2;
                        if (k - UNIT_LINK_COUNT).is_multiple_of(2) {
                            self.mem_requests[c].arrival_after(now)
                        } else if let Some(a) = &self.answers[c] {
                            FifoView::arrival_after(a, now)
                        } else {
                            self.mem_responses[c].arrival_after(now)
                        }
                    }
                }
            }
        }
    };
}

unit_links! {
    eye_requests: EyeRayRequest = CONTROLLER -> RAY_CASTER,
    eye_hits: EyeHit = RAY_CASTER -> CONTROLLER,
    /// The photon gatherer's two queues of the controller's gathers at `x`
    /// (the seed's "separated into two queues until processed").
    caustic_gathers: HitGather = CONTROLLER -> GATHERER,
    importance_gathers: HitGather = CONTROLLER -> GATHERER,
    gather_results: GatherResult = GATHERER -> CONTROLLER,
    final_gather_rays: FinalGatherRequest = CONTROLLER -> RAY_CASTER,
    secondary_hits: SecondaryHit = RAY_CASTER -> GATHERER,
    final_gather_misses: FinalGatherMiss = RAY_CASTER -> CONTROLLER,
    indirect_results: IndirectResult = GATHERER -> CONTROLLER,
}

impl ChipLinks {
    /// The response side of memory channel `c`: its FIFO, or the fused
    /// answer path standing for it.
    pub fn responses(&self, c: Channel) -> &dyn FifoView {
        match &self.answers[c] {
            Some(a) => a,
            None => &self.mem_responses[c],
        }
    }
}
