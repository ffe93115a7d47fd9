//! The waveform file as it is written: its format (VCD or FST), its
//! signal definitions, and the value changes.

use std::io::{BufWriter, Seek, Write};

use super::signals::{Def, Kind, Value};
use crate::chip::observers::trace::Counting;

/// `trace.fst` or `trace.vcd`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum WaveFormat {
    /// FST: compact, read by GTKWave and Surfer.
    Fst,
    /// VCD: plain text, read by every waveform viewer.
    Vcd,
}

impl WaveFormat {
    pub fn file_name(self) -> &'static str {
        match self {
            WaveFormat::Fst => "trace.fst",
            WaveFormat::Vcd => "trace.vcd",
        }
    }

    /// [bytes] A generous size of one value change, for the estimate.
    pub(super) fn change_bytes(self) -> u64 {
        match self {
            WaveFormat::Fst => 4,
            WaveFormat::Vcd => 16,
        }
    }
}

/// Where a waveform is written (FST seeks back to finish its header).
pub trait WaveOut: Write + Seek {}
impl<T: Write + Seek + ?Sized> WaveOut for T {}

type Out<'a> = BufWriter<&'a mut dyn WaveOut>;

/// The file being written.
pub(super) enum Sink<'a> {
    Vcd {
        w: vcd::Writer<Counting<Out<'a>>>,
        ids: Vec<vcd::IdCode>,
    },
    Fst {
        body: Box<fst_writer::FstBodyWriter<Out<'a>>>,
        ids: Vec<fst_writer::FstSignalId>,
        kinds: Vec<Kind>,
        /// [bytes] Value changes already flushed to the file.
        flushed: u64,
    },
}

/// [bytes] The FST writer keeps changes in memory up to this, then flushes.
const FST_FLUSH_BYTES: usize = 16 << 20;

fn fst_error(e: fst_writer::FstWriteError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// `value` as `width` ASCII binary digits, most significant first.
pub(super) fn bits(value: u64, width: u32) -> Vec<u8> {
    (0..width)
        .rev()
        .map(|i| {
            if i < 64 && value >> i & 1 == 1 {
                b'1'
            } else {
                b'0'
            }
        })
        .collect()
}

/// `s` as 64 bits of ASCII, right-aligned (a Verilog string).
fn ascii64(s: &str) -> u64 {
    s.bytes().take(8).fold(0u64, |v, b| v << 8 | b as u64)
}

impl<'a> Sink<'a> {
    pub(super) fn new(
        format: WaveFormat,
        out: &'a mut dyn WaveOut,
        defs: &[Def],
        start_ps: u64,
    ) -> std::io::Result<Self> {
        let out = BufWriter::new(out);
        let version = format!("pmsim {}", env!("CARGO_PKG_VERSION"));
        match format {
            WaveFormat::Vcd => {
                let mut w = vcd::Writer::new(Counting {
                    inner: out,
                    bytes: 0,
                });
                w.version(&version)?;
                w.timescale(1, vcd::TimescaleUnit::PS)?;
                let mut ids = Vec::new();
                for d in defs {
                    match d {
                        Def::Scope(name) => w.add_module(name)?,
                        Def::Up => w.upscope()?,
                        Def::Var(name, kind) => {
                            let (t, width) = match kind {
                                Kind::Int(n) => (vcd::VarType::Integer, *n),
                                Kind::Str => (vcd::VarType::String, 1),
                                Kind::Real => (vcd::VarType::Real, 64),
                            };
                            ids.push(w.add_var(t, width, name, None)?);
                        }
                    }
                }
                w.enddefinitions()?;
                Ok(Sink::Vcd { w, ids })
            }
            WaveFormat::Fst => {
                use fst_writer::*;
                let info = FstInfo {
                    start_time: start_ps,
                    timescale_exponent: -12,
                    version,
                    // No date: every output is the same for the same run.
                    date: String::new(),
                    file_type: FstFileType::Verilog,
                };
                let mut h = FstHeaderWriter::new(out, &info).map_err(fst_error)?;
                let (mut ids, mut kinds) = (Vec::new(), Vec::new());
                for d in defs {
                    match d {
                        Def::Scope(name) => {
                            h.scope(name, "", FstScopeType::Module).map_err(fst_error)?
                        }
                        Def::Up => h.up_scope().map_err(fst_error)?,
                        Def::Var(name, kind) => {
                            let (signal, t) = match kind {
                                Kind::Int(n) => (FstSignalType::bit_vec(*n), FstVarType::Integer),
                                Kind::Str => (FstSignalType::bit_vec(64), FstVarType::Reg),
                                Kind::Real => (FstSignalType::real(), FstVarType::Real),
                            };
                            let id = h
                                .var(name, signal, t, FstVarDirection::Implicit, None)
                                .map_err(fst_error)?;
                            ids.push(id);
                            kinds.push(*kind);
                        }
                    }
                }
                let body = Box::new(h.finish().map_err(fst_error)?);
                Ok(Sink::Fst {
                    body,
                    ids,
                    kinds,
                    flushed: 0,
                })
            }
        }
    }

    pub(super) fn time(&mut self, ps: u64) -> std::io::Result<()> {
        match self {
            Sink::Vcd { w, .. } => w.timestamp(ps),
            Sink::Fst { body, .. } => body.time_change(ps).map_err(fst_error),
        }
    }

    pub(super) fn change(&mut self, i: usize, v: Value) -> std::io::Result<()> {
        match self {
            Sink::Vcd { w, ids, .. } => {
                let id = ids[i];
                match v {
                    Value::Int(n) => {
                        let width = 64 - n.leading_zeros().min(63);
                        let digits = (0..width).rev().map(|b| {
                            if n >> b & 1 == 1 {
                                vcd::Value::V1
                            } else {
                                vcd::Value::V0
                            }
                        });
                        w.change_vector(id, digits)
                    }
                    Value::Str(s) => w.change_string(id, s),
                    Value::Real(r) => w.change_real(id, r),
                    Value::X => w.change_vector(id, [vcd::Value::X]),
                }
            }
            Sink::Fst {
                body,
                ids,
                kinds,
                flushed,
            } => {
                let id = ids[i];
                let bytes = match (v, kinds[i]) {
                    (Value::Int(n), Kind::Int(width)) => bits(n, width),
                    (Value::Str(s), _) => bits(ascii64(s), 64),
                    (Value::Real(r), _) => r.to_le_bytes().to_vec(),
                    (Value::X, Kind::Int(width)) => vec![b'x'; width as usize],
                    (v, k) => unreachable!("value {v:?} of a {k:?} signal"),
                };
                body.signal_change(id, &bytes).map_err(fst_error)?;
                if body.size() > FST_FLUSH_BYTES {
                    *flushed += body.size() as u64;
                    body.flush().map_err(fst_error)?;
                }
                Ok(())
            }
        }
    }

    /// [bytes] Written so far (FST: flushed plus buffered, uncompressed).
    pub(super) fn bytes(&mut self) -> u64 {
        match self {
            Sink::Vcd { w, .. } => w.writer().bytes,
            Sink::Fst { body, flushed, .. } => *flushed + body.size() as u64,
        }
    }

    pub(super) fn finish(self, end_ps: u64) -> std::io::Result<()> {
        match self {
            Sink::Vcd { mut w, .. } => {
                w.timestamp(end_ps)?;
                w.flush()
            }
            Sink::Fst { mut body, .. } => {
                body.time_change(end_ps).map_err(fst_error)?;
                let mut out = body.finish().map_err(fst_error)?;
                out.flush()
            }
        }
    }
}
