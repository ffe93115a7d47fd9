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
//! worker records the reads as the [`Step`]s the clocked thread's own
//! recorder would, so that thread only copies them; at most
//! [`MAX_PENDING`] jobs wait per chip, so the work held ahead stays a few
//! MiB. Jobs go to the workers in batches of [`BATCH`].

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::chip::messages::SecondaryHit;
use crate::chip::steps::{Step, StepRecorder};
use crate::chip::world::World;
use crate::math::Color;
use crate::memory::{MapRegion, MemoryObserver};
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

/// [bytes] What a worker holds per record read (the estimate counts it):
/// a [`Step`], so the clocked thread only copies the reads.
pub const BYTES_PER_READ: u64 = std::mem::size_of::<Step>() as u64;

/// Jobs handed to the workers at once. A worker asleep on an empty queue
/// is woken by the system (a context switch each); sending jobs in small
/// batches wakes it a few times less often, and a gather that waits for a
/// job still in the batch sends it first.
const BATCH: usize = 8;

/// The indirect gather of `hit`, its reads told to `observer`.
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

/// A gatherer's end of the workers: jobs out, work back by request id.
pub struct AheadPort {
    jobs: Sender<Vec<Job>>,
    /// Jobs submitted and not yet sent (at most [`BATCH`]).
    outbox: Vec<Job>,
    done: Receiver<(u64, IndirectWork)>,
    chip: usize,
    /// Work that came back before its gather started.
    ready: HashMap<u64, IndirectWork>,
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
        self.outbox.push(Job {
            chip: self.chip,
            hit,
        });
        self.pending += 1;
        if self.outbox.len() >= BATCH {
            self.send();
        }
    }

    /// Hand the jobs not yet sent to the workers.
    fn send(&mut self) {
        if self.outbox.is_empty() {
            return;
        }
        let batch = std::mem::replace(&mut self.outbox, Vec::with_capacity(BATCH));
        if self.jobs.send(batch).is_err() {
            self.broken = true;
        }
    }

    /// The work of request `id`, waiting for it if a worker still has it,
    /// its reads copied into `steps`; `None` if it was
    /// never submitted or the workers are gone.
    pub fn take(&mut self, id: u64, mut steps: Vec<Step>) -> Option<IndirectWork> {
        let work = self.wait(id)?;
        steps.extend_from_slice(&work.steps);
        Some(IndirectWork { steps, ..work })
    }

    fn wait(&mut self, id: u64) -> Option<IndirectWork> {
        if let Some(work) = self.ready.remove(&id) {
            self.pending -= 1;
            return Some(work);
        }
        self.send();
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
    let (jobs_tx, jobs_rx) = channel::<Vec<Job>>();
    let jobs_rx = Arc::new(Mutex::new(jobs_rx));
    let stop = Arc::new(AtomicBool::new(false));
    let mut done_txs = Vec::with_capacity(chips);
    let mut ports = Vec::with_capacity(chips);
    for chip in 0..chips {
        let (done_tx, done_rx) = channel();
        done_txs.push(done_tx);
        ports.push(AheadPort {
            jobs: jobs_tx.clone(),
            outbox: Vec::with_capacity(BATCH),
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
    jobs: &Mutex<Receiver<Vec<Job>>>,
    done: &[Sender<(u64, IndirectWork)>],
    stop: &AtomicBool,
) {
    let mut scratch = KnnScratch::default();
    let mut steps = Vec::new();
    loop {
        // Poll, so a stopped run ends its workers even if a port lingers.
        let batch = match jobs.lock() {
            Ok(rx) => rx.recv_timeout(Duration::from_millis(20)),
            Err(_) => return,
        };
        match batch {
            Ok(batch) => {
                for job in batch {
                    // Recorded into a reused buffer, sent at its exact size.
                    let work = indirect_work(world, &job.hit, &mut scratch, steps);
                    let sent = IndirectWork {
                        steps: work.steps.to_vec(),
                        ..work
                    };
                    steps = work.steps;
                    steps.clear();
                    if done[job.chip].send((job.hit.id, sent)).is_err() {
                        return;
                    }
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
                let got = port.take(h.id, Vec::new()).expect("submitted");
                assert_eq!(got.steps, want.steps);
                assert_eq!(got.radiance, want.radiance);
                assert_eq!(got.irradiance, want.irradiance);
            }
            assert!(port.take(hits[3].id, Vec::new()).is_none(), "taken already");
            assert!(port.take(1000, Vec::new()).is_none(), "never submitted");
        });
    }
}
