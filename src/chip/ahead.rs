//! Functional work ahead of the clock. What an indirect gather reads and
//! what it returns depend only on its secondary hit, never on timing, so
//! worker threads compute it while the hit waits in its hash queue, and the
//! clocked thread only replays the records it read ([`Step`]s). The result
//! is the same function of the same input on either thread, so the image
//! and every output are identical whatever the thread count.
//!
//! The gatherer hands each hit to [`AheadPort::submit`] when it enters a
//! hash queue and takes the work back with [`AheadPort::take`] when the
//! gather starts; a job not done yet is waited for. Should the workers be
//! gone, the gatherer computes inline, as it does with one thread. A
//! worker keeps the reads packed, 4 bytes each (the kind and the record),
//! and at most [`MAX_PENDING`] jobs wait per chip, so the work held ahead
//! stays a few MiB; the clocked thread turns the reads into [`Step`]s when
//! the gather starts, as its own recorder would.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::chip::messages::SecondaryHit;
use crate::chip::steps::{Step, StepRecorder};
use crate::chip::world::World;
use crate::math::Color;
use crate::memory::{DataKind, MapRegion, MemoryObserver};
use crate::photon::KnnScratch;
use crate::render::functional::indirect_contribution;

/// An indirect gather's work: the records it read and its two values.
pub struct IndirectWork {
    pub steps: Vec<Step>,
    pub radiance: Color,
    pub irradiance: Color,
}

/// The indirect gather of `hit`, its reads recorded as steps (the one
/// function both threads run).
pub fn indirect_work(
    world: &World,
    hit: &SecondaryHit,
    scratch: &mut KnnScratch,
    mut steps: Vec<Step>,
) -> IndirectWork {
    let mut recorder = StepRecorder::new(&mut steps, &world.layout, MapRegion::Global);
    let (radiance, irradiance) = gather(world, hit, scratch, &mut recorder);
    IndirectWork {
        steps,
        radiance,
        irradiance,
    }
}

/// Jobs a chip may have submitted and not taken; a hit beyond them is
/// gathered inline when it starts.
pub const MAX_PENDING: usize = 4096;

/// [bytes] What a worker holds per record read (the estimate counts it).
pub const BYTES_PER_PACKED_READ: u64 = 4;

/// Bits of a packed read that hold the record's index (the kind above).
const INDEX_BITS: u32 = 29;

/// The reads of a gather, packed: kind and record index in a `u32`.
#[derive(Default)]
struct PackedReads {
    reads: Vec<u32>,
    /// A record index too large to pack: the work is done inline instead.
    overflow: bool,
}

impl MemoryObserver for PackedReads {
    fn touch(&mut self, kind: DataKind, index: u32) {
        if index >> INDEX_BITS != 0 {
            self.overflow = true;
        }
        self.reads.push((kind as u32) << INDEX_BITS | index);
    }
}

/// A worker's result: the packed reads and the two values.
struct Packed {
    reads: Vec<u32>,
    radiance: Color,
    irradiance: Color,
}

/// The indirect gather of `hit`, its reads told to `observer`: the one
/// computation behind [`indirect_work`] and [`packed_work`].
fn gather<O: MemoryObserver>(
    world: &World,
    hit: &SecondaryHit,
    scratch: &mut KnnScratch,
    observer: &mut O,
) -> (Color, Color) {
    indirect_contribution(
        &world.maps.global,
        &hit.y,
        hit.weight,
        hit.irradiance_weight,
        world.config.gather.k as usize,
        world.resolved.max_radius,
        scratch,
        observer,
    )
}

struct Job {
    chip: usize,
    hit: SecondaryHit,
}

/// The worker's side of [`indirect_work`]: the same gather, its reads
/// packed; `None` if a record index does not pack.
fn packed_work(world: &World, hit: &SecondaryHit, scratch: &mut KnnScratch) -> Option<Packed> {
    let mut reads = PackedReads::default();
    let (radiance, irradiance) = gather(world, hit, scratch, &mut reads);
    (!reads.overflow).then_some(Packed {
        reads: reads.reads,
        radiance,
        irradiance,
    })
}

/// A gatherer's end of the workers: jobs out, work back by request id.
pub struct AheadPort {
    jobs: Sender<Job>,
    done: Receiver<(u64, Option<Packed>)>,
    chip: usize,
    /// Work that came back before its gather started.
    ready: HashMap<u64, Option<Packed>>,
    /// Jobs submitted and not yet taken.
    pending: usize,
    broken: bool,
}

impl AheadPort {
    /// Start the work of `hit` on a worker.
    pub fn submit(&mut self, hit: SecondaryHit) {
        if self.broken || self.pending >= MAX_PENDING {
            return;
        }
        let job = Job {
            chip: self.chip,
            hit,
        };
        if self.jobs.send(job).is_ok() {
            self.pending += 1;
        } else {
            self.broken = true;
        }
    }

    /// The work of request `id`, waiting for it if a worker still has it,
    /// its reads recorded into `steps`; `None` if it was
    /// never submitted or the workers are gone.
    pub fn take(&mut self, id: u64, world: &World, mut steps: Vec<Step>) -> Option<IndirectWork> {
        let packed = self.wait(id)??;
        let mut recorder = StepRecorder::new(&mut steps, &world.layout, MapRegion::Global);
        for &read in &packed.reads {
            let kind = DataKind::ALL[(read >> INDEX_BITS) as usize];
            recorder.touch(kind, read & ((1 << INDEX_BITS) - 1));
        }
        Some(IndirectWork {
            steps,
            radiance: packed.radiance,
            irradiance: packed.irradiance,
        })
    }

    fn wait(&mut self, id: u64) -> Option<Option<Packed>> {
        if let Some(work) = self.ready.remove(&id) {
            self.pending -= 1;
            return Some(work);
        }
        while !self.broken && self.pending > self.ready.len() {
            match self.done.recv() {
                Ok((got, work)) if got == id => {
                    self.pending -= 1;
                    return Some(work);
                }
                Ok((got, work)) => {
                    self.ready.insert(got, work);
                }
                Err(_) => self.broken = true,
            }
        }
        None
    }
}

/// How many worker threads a timing run uses: one fewer than the threads
/// it may use (the clocked thread is one), and none with one thread.
pub fn workers(threads: usize) -> usize {
    threads.saturating_sub(1).min(4)
}

/// Stops the workers when dropped, on success, error or unwinding alike.
pub struct Stop(Arc<AtomicBool>);

impl Drop for Stop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// Start `workers` threads in `scope` serving `chips` gatherers; returns a
/// port per chip and the guard that stops them.
pub fn start<'scope, 'env>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    world: &'env World<'env>,
    chips: usize,
    workers: usize,
) -> (Vec<AheadPort>, Stop) {
    let (jobs_tx, jobs_rx) = channel::<Job>();
    let jobs_rx = Arc::new(Mutex::new(jobs_rx));
    let stop = Arc::new(AtomicBool::new(false));
    let mut done_txs = Vec::with_capacity(chips);
    let mut ports = Vec::with_capacity(chips);
    for chip in 0..chips {
        let (done_tx, done_rx) = channel();
        done_txs.push(done_tx);
        ports.push(AheadPort {
            jobs: jobs_tx.clone(),
            done: done_rx,
            chip,
            ready: HashMap::new(),
            pending: 0,
            broken: false,
        });
    }
    for _ in 0..workers {
        let (jobs, done, stop) = (jobs_rx.clone(), done_txs.clone(), stop.clone());
        scope.spawn(move || work(world, &jobs, &done, &stop));
    }
    (ports, Stop(stop))
}

fn work(
    world: &World,
    jobs: &Mutex<Receiver<Job>>,
    done: &[Sender<(u64, Option<Packed>)>],
    stop: &AtomicBool,
) {
    let mut scratch = KnnScratch::default();
    loop {
        // Poll, so a stopped run ends its workers even if a port lingers.
        let job = match jobs.lock() {
            Ok(rx) => rx.recv_timeout(Duration::from_millis(20)),
            Err(_) => return,
        };
        match job {
            Ok(job) => {
                let work = packed_work(world, &job.hit, &mut scratch);
                if done[job.chip].send((job.hit.id, work)).is_err() {
                    return;
                }
            }
            Err(RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => {}
            Err(_) => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::testing::Bench;
    use crate::math::Color;
    use crate::render::final_gather::SecondaryPoint;

    fn hit(id: u64, point: crate::render::ShadingPoint) -> SecondaryHit {
        SecondaryHit {
            id,
            slot: 0,
            pixel: 0,
            point: 0,
            sample: 0,
            weight: Color::ONE,
            irradiance_weight: 0.5,
            y: SecondaryPoint {
                point,
                throughput: Color::ONE,
            },
            bounce_rays: 0,
        }
    }

    #[test]
    fn workers_give_the_inline_work_in_any_order_of_taking() {
        let bench = Bench::new(&[]);
        let world = bench.world();
        // Eye hits of an 8x8 frame stand in for final-gather hits.
        let hits: Vec<SecondaryHit> = (0..64)
            .filter_map(|p| {
                let e = crate::render::eye::trace_eye(
                    &bench.scene,
                    8,
                    8,
                    p % 8,
                    p / 8,
                    0,
                    1,
                    8,
                    1,
                    &mut crate::memory::NoObserver,
                );
                e.point.map(|at| hit(p as u64, at))
            })
            .collect();
        assert!(hits.len() > 40);
        let inline: Vec<IndirectWork> = hits
            .iter()
            .map(|h| indirect_work(&world, h, &mut KnnScratch::default(), Vec::new()))
            .collect();
        assert!(
            inline.iter().any(|w| w.steps.len() > 10),
            "the gathers read records"
        );
        std::thread::scope(|scope| {
            let (mut ports, _stop) = start(scope, &world, 1, 3);
            let port = &mut ports[0];
            for h in &hits {
                port.submit(*h);
            }
            // Taken backwards: every other result arrives before its turn.
            for (h, want) in hits.iter().zip(&inline).rev() {
                let got = port.take(h.id, &world, Vec::new()).expect("submitted");
                assert_eq!(got.steps, want.steps);
                assert_eq!(got.radiance, want.radiance);
                assert_eq!(got.irradiance, want.irradiance);
            }
            assert!(
                port.take(hits[3].id, &world, Vec::new()).is_none(),
                "taken already"
            );
            assert!(
                port.take(1000, &world, Vec::new()).is_none(),
                "never submitted"
            );
        });
    }
}
