//! The signals of a system: their scopes, names and kinds, where each
//! value is read from, and the DRAM bandwidth meters.

use crate::chip::system::System;

/// A signal's value.
#[derive(Clone, Copy, Debug)]
pub(super) enum Value {
    Int(u64),
    Str(&'static str),
    Real(f64),
    /// Unknown: a chip with no tile.
    X,
}

impl PartialEq for Value {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Value::Int(a), Value::Int(b)) => a == b,
            (Value::Str(a), Value::Str(b)) => a == b,
            (Value::Real(a), Value::Real(b)) => a.to_bits() == b.to_bits(),
            (Value::X, Value::X) => true,
            _ => false,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Kind {
    /// An unsigned integer of this many bits.
    Int(u32),
    /// A short name: a VCD string, 64 bits of ASCII in FST.
    Str,
    Real,
}

/// What a signal reads, by chip `c`, unit `j` (its index in the chip's
/// tick order), port `p` and FIFO `k`.
#[derive(Clone, Copy, Debug)]
pub(super) enum Source {
    HostState,
    Tile(usize),
    TilesOpen(usize),
    State(usize, usize),
    BusyPipelines(usize, usize),
    Hits(usize, usize),
    Misses(usize, usize),
    Mshrs(usize, usize),
    ReadBytes(usize, usize),
    WriteBytes(usize, usize),
    /// Index into the recorder's bandwidth meters.
    Gbps(usize),
    Requests(usize, usize, usize),
    BytesInFlight(usize, usize, usize),
    Fifo(usize, usize),
}

/// One line of the hierarchy: a scope opens or closes, or a signal.
#[derive(Clone, Debug)]
pub(super) enum Def {
    Scope(String),
    Up,
    Var(&'static str, Kind),
}

/// Bytes moved through a DRAM (or one of its ports), for a `gbps` signal.
#[derive(Clone, Copy, Debug)]
pub(super) struct Meter {
    pub(super) chip: usize,
    pub(super) unit: usize,
    /// `None`: the whole DRAM.
    pub(super) port: Option<usize>,
    /// [bytes] Moved by the last bucket's end.
    pub(super) at_bucket: u64,
}

/// The hierarchy and the sources of a system's signals, in one order.
pub(super) fn layout(system: &System) -> (Vec<Def>, Vec<Source>, Vec<Meter>) {
    let mut defs = vec![Def::Scope("pmsim".into()), Def::Scope("host".into())];
    let mut sources = vec![Source::HostState];
    let mut meters = Vec::new();
    defs.push(Def::Var("state", Kind::Str));
    defs.push(Def::Up);
    for (c, chip) in system.chips.iter().enumerate() {
        defs.push(Def::Scope(format!("chip{c}")));
        let mut var = |defs: &mut Vec<Def>, name, kind, source| {
            defs.push(Def::Var(name, kind));
            sources.push(source);
        };
        var(&mut defs, "tile", Kind::Int(32), Source::Tile(c));
        var(&mut defs, "tiles_open", Kind::Int(32), Source::TilesOpen(c));
        for (j, u) in chip.units.iter().enumerate() {
            defs.push(Def::Scope(u.name().to_string()));
            var(&mut defs, "state", Kind::Str, Source::State(c, j));
            let p = u.probe();
            if p.busy_pipelines.is_some() {
                let s = Source::BusyPipelines(c, j);
                var(&mut defs, "busy_pipelines", Kind::Int(32), s);
            }
            if p.cache.is_some() {
                var(&mut defs, "hits", Kind::Int(64), Source::Hits(c, j));
                var(&mut defs, "misses", Kind::Int(64), Source::Misses(c, j));
                var(&mut defs, "mshrs", Kind::Int(32), Source::Mshrs(c, j));
            }
            if let Some((_, ports)) = &p.dram {
                var(
                    &mut defs,
                    "read_bytes",
                    Kind::Int(64),
                    Source::ReadBytes(c, j),
                );
                var(
                    &mut defs,
                    "write_bytes",
                    Kind::Int(64),
                    Source::WriteBytes(c, j),
                );
                let meter = |port| Meter {
                    chip: c,
                    unit: j,
                    port,
                    at_bucket: 0,
                };
                var(&mut defs, "gbps", Kind::Real, Source::Gbps(meters.len()));
                meters.push(meter(None));
                for (port, dp) in ports.iter().enumerate() {
                    defs.push(Def::Scope(dp.name.to_string()));
                    let s = Source::Requests(c, j, port);
                    var(&mut defs, "requests", Kind::Int(32), s);
                    let s = Source::BytesInFlight(c, j, port);
                    var(&mut defs, "bytes_in_flight", Kind::Int(32), s);
                    var(&mut defs, "gbps", Kind::Real, Source::Gbps(meters.len()));
                    meters.push(meter(Some(port)));
                    defs.push(Def::Up);
                }
            }
            defs.push(Def::Up);
        }
        defs.push(Def::Scope("fifos".into()));
        for (k, f) in system.fifo_views(c).enumerate() {
            var(&mut defs, f.name(), Kind::Int(32), Source::Fifo(c, k));
        }
        defs.push(Def::Up);
        defs.push(Def::Up);
    }
    defs.push(Def::Up);
    (defs, sources, meters)
}
