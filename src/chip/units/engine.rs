//! A multithreaded datapath: `pipelines` pipelines, each holding up to
//! `contexts_per_pipeline` jobs (rays or gathers) in flight.
//!
//! A job is the list of records its functional algorithm read, in order
//! ([`Step`]s), and a result. Each step is a dependent fetch followed by
//! work: the context sends one request per cache line of the record, waits
//! for all of them, then occupies its pipeline for the step's cycles (one
//! context computes per pipeline per cycle, round-robin among those ready).
//! Other contexts wait on memory meanwhile, which is how the pipeline hides
//! latency. A job whose steps are done hands its result to the unit, which
//! sends it on; until it can, the context stays taken.
//!
//! Abstracted away: prefetching, and any overlap between the fetch of one
//! record and the test of the previous one within a job (the traversals are
//! pointer chases).

use crate::chip::kernel::answers::AnswerSource;
use crate::chip::kernel::fifo::Fifo;
use crate::chip::kernel::ring::IdRing;
use crate::chip::kernel::state::{StateCounts, UnitState};
use crate::chip::kernel::unit::Probe;
use crate::chip::messages::MemRequest;
use crate::chip::steps::{KINDS, Step};
#[cfg(test)]
use crate::memory::DataKind;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Free,
    /// Lines of the current step still to request.
    Issuing,
    /// Requests sent, `outstanding` responses to come.
    Waiting,
    /// Data in; queued for, or using, the pipeline.
    Computing,
    /// All steps done; the result waits to be sent.
    Done,
}

struct Context<R> {
    phase: Phase,
    steps: Vec<Step>,
    next: usize,
    /// [cycles] Work after the last step (setup, shading, the estimate).
    final_cycles: u32,
    final_done: bool,
    /// Next line address of the current step to request, and its end.
    issue_at: u64,
    issue_end: u64,
    outstanding: u32,
    result: Option<R>,
}

/// Counters of an engine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EngineStats {
    pub jobs: u64,
    pub steps: u64,
    /// [pipeline x cycles] Cycles in which a pipeline computed.
    pub pipeline_busy_cycles: u64,
    pub memory_requests: u64,
    /// [bytes] Bytes of the records the jobs read, by `DataKind as usize`,
    /// before any cache: the algorithm's demand.
    pub demand_bytes: [u64; 5],
}

/// What an engine did in one cycle.
#[derive(Clone, Copy, Debug, Default)]
pub struct Activity {
    /// Some pipeline computed.
    pub computed: bool,
    /// A memory request or response moved, or a pipeline finished or
    /// started a step.
    pub moved: bool,
}

/// The context a pipeline computes for, until a cycle.
#[derive(Clone, Copy, Debug)]
struct Computing {
    context: u32,
    /// [cycle] `u64::MAX` for a free pipeline (so a free one never finishes).
    until: u64,
}

impl Computing {
    const NONE: Computing = Computing {
        context: 0,
        until: u64::MAX,
    };

    #[inline]
    fn is_free(&self) -> bool {
        self.until == u64::MAX
    }
}

/// The queues a context moves through: issuing its lines, ready to
/// compute on its pipeline, done per output class (apart from the contexts,
/// so the pipeline loop can move one on while it holds a pipeline).
struct Queues {
    /// Contexts with lines to request, oldest first.
    issuing: IdRing,
    /// Per pipeline: contexts ready to compute.
    ready: Vec<IdRing>,
    /// Per output class: contexts whose result waits to be sent, oldest first.
    done: Vec<IdRing>,
    /// Output class of each context's job.
    class: Vec<u8>,
}

impl Queues {
    /// Move context `i` of `pipeline` on to its next step, its final work,
    /// or done.
    #[inline(always)]
    fn advance<R>(&mut self, contexts: &mut [Context<R>], line: u64, i: u32, pipeline: usize) {
        let c = &mut contexts[i as usize];
        if let Some(step) = c.steps.get(c.next) {
            // Lines are a power of two (validated): the line's start by mask.
            c.issue_at = step.address() & !(line - 1);
            c.issue_end = step.address() + step.bytes() as u64;
            c.outstanding = 0;
            c.phase = Phase::Issuing;
            self.issuing.push_back(i);
        } else if !c.final_done && c.final_cycles > 0 {
            c.phase = Phase::Computing;
            self.ready[pipeline].push_back(i);
        } else {
            c.phase = Phase::Done;
            self.done[self.class[i as usize] as usize].push_back(i);
        }
    }
}

pub struct Engine<R> {
    contexts: Vec<Context<R>>,
    /// The pipeline of each context (a table, so the hot path divides nothing).
    pipeline_of: Vec<u16>,
    /// Free contexts, taken from the front (interleaved across pipelines).
    free: IdRing,
    queues: Queues,
    /// Per pipeline: the context it computes for.
    computing: Vec<Computing>,
    line_bytes: u64,
    /// [cycles] Work per record, by [`Step::kind_bits`].
    step_cycles: [u32; 8],
    waiting: usize,
    /// Pipelines that computed in the last tick (repeated when skipping).
    last_busy_pipelines: u64,
    pub stats: EngineStats,
    /// Latency of each line request, hits and misses apart.
    pub latency: crate::chip::kernel::latency::RequestLatency,
}

pub use crate::chip::kernel::latency::CONTEXT_BITS;

impl<R> Engine<R> {
    /// An engine whose results go to `classes` different outputs, working
    /// `step_cycles[kind]` cycles on each record of a kind.
    pub fn new(
        pipelines: u32,
        contexts_per_pipeline: u32,
        line_bytes: u32,
        classes: usize,
        step_cycles: [u32; 5],
    ) -> Self {
        let (p, c) = (pipelines as usize, contexts_per_pipeline as usize);
        let contexts = (0..p * c)
            .map(|_| Context {
                phase: Phase::Free,
                steps: Vec::new(),
                next: 0,
                final_cycles: 0,
                final_done: false,
                issue_at: 0,
                issue_end: 0,
                outstanding: 0,
                result: None,
            })
            .collect();
        // Context i of pipeline j is `j * c + i`; hand them out round-robin
        // over pipelines so light load spreads.
        let mut free = IdRing::with_capacity(p * c);
        for i in 0..c {
            for j in 0..p {
                free.push_back((j * c + i) as u32);
            }
        }
        Engine {
            contexts,
            pipeline_of: (0..p * c).map(|i| (i / c) as u16).collect(),
            free,
            queues: Queues {
                issuing: IdRing::with_capacity(p * c),
                ready: vec![IdRing::with_capacity(c); p],
                done: vec![IdRing::with_capacity(p * c); classes],
                class: vec![0; p * c],
            },
            computing: vec![Computing::NONE; p],
            line_bytes: line_bytes as u64,
            step_cycles: std::array::from_fn(|k| step_cycles[KINDS[k] as usize]),
            waiting: 0,
            last_busy_pipelines: 0,
            stats: EngineStats::default(),
            latency: crate::chip::kernel::latency::RequestLatency::new(),
        }
    }

    pub fn has_free_context(&self) -> bool {
        !self.free.is_empty()
    }

    /// Jobs started and not yet taken back with [`Engine::take_done`].
    pub fn busy_contexts(&self) -> usize {
        self.contexts.len() - self.free.len()
    }

    /// A recycled step buffer for the next job (keeps allocations down).
    pub fn step_buffer(&mut self) -> Vec<Step> {
        let i = self.free.front().expect("caller checked has_free_context");
        let mut v = std::mem::take(&mut self.contexts[i as usize].steps);
        v.clear();
        v
    }

    /// Start a job on a free context; its result goes to output `class`.
    pub fn start(&mut self, steps: Vec<Step>, final_cycles: u32, class: usize, result: R) {
        let i = self
            .free
            .pop_front()
            .expect("caller checked has_free_context");
        self.stats.jobs += 1;
        for step in &steps {
            self.stats.demand_bytes[step.kind() as usize] += step.bytes() as u64;
        }
        self.queues.class[i as usize] = class as u8;
        let c = &mut self.contexts[i as usize];
        c.steps = steps;
        c.next = 0;
        c.final_cycles = final_cycles;
        c.final_done = false;
        c.result = Some(result);
        self.advance(i);
    }

    /// Move context `i` on to its next step, its final work, or done.
    fn advance(&mut self, i: u32) {
        let pipeline = self.pipeline_of[i as usize] as usize;
        self.queues
            .advance(&mut self.contexts, self.line_bytes, i, pipeline);
    }

    /// The oldest finished result of output `class`; frees its context.
    pub fn take_done(&mut self, class: usize) -> Option<R> {
        let i = self.queues.done[class].pop_front()?;
        let c = &mut self.contexts[i as usize];
        c.phase = Phase::Free;
        self.free.push_back(i);
        c.result.take()
    }

    /// Send the oldest finished result of `class` into `out`, if it has room
    /// and its link is free (one per output per cycle). `message` unwraps
    /// the result, which is of the class's kind. Returns whether one went.
    #[inline]
    pub fn send_done<M: crate::chip::messages::Message>(
        &mut self,
        now: u64,
        class: usize,
        out: &mut Fifo<M>,
        message: impl FnOnce(R) -> M,
    ) -> bool {
        if self.queues.done[class].is_empty() || !out.can_push(now) {
            return false;
        }
        let Some(result) = self.take_done(class) else {
            return false;
        };
        let sent = out.push(now, message(result)).is_ok();
        debug_assert!(sent, "checked not full");
        sent
    }

    /// The state of the unit this engine is, after a cycle that did
    /// `activity` and in which the unit `moved_messages` (accepted a job or
    /// sent a result). `output_full[class]` says whether that class's FIFO
    /// blocks its next result ([`Fifo::blocks`]: full, or its link busy
    /// beyond the next cycle); `more_work` whether work may still arrive.
    pub fn state(
        &self,
        activity: Activity,
        moved_messages: bool,
        output_full: &[bool],
        more_work: bool,
    ) -> UnitState {
        let blocked = output_full
            .iter()
            .enumerate()
            .any(|(class, &full)| full && self.has_done_in(class));
        // A result whose FIFO has room waits only for the one-per-cycle send
        // port: the unit is still working. Blocked means the FIFO is full.
        if activity.computed || moved_messages || (self.has_done() && !blocked) {
            UnitState::Busy
        } else if blocked {
            UnitState::Blocked
        } else if self.waiting_memory() {
            UnitState::MemWait
        } else if more_work || self.busy_contexts() > 0 {
            UnitState::Starved
        } else {
            UnitState::Idle
        }
    }

    /// Account `cycles` more cycles like the last tick, in which nothing moved.
    pub fn repeat_last(&mut self, cycles: u64) {
        self.stats.pipeline_busy_cycles += self.last_busy_pipelines * cycles;
    }

    /// The first cycle after `now` in which a computing pipeline finishes.
    pub fn next_event(&self, now: u64) -> Option<u64> {
        self.computing
            .iter()
            .map(|c| c.until)
            .filter(|&c| c > now && c != Computing::NONE.until)
            .min()
    }

    /// Some context waits for memory or has requests to send.
    pub fn waiting_memory(&self) -> bool {
        self.waiting > 0 || !self.queues.issuing.is_empty()
    }

    pub fn has_done(&self) -> bool {
        self.queues.done.iter().any(|d| !d.is_empty())
    }

    /// Some result of output `class` waits to be sent.
    pub fn has_done_in(&self, class: usize) -> bool {
        !self.queues.done[class].is_empty()
    }

    /// [`Engine::tick`] on memory channel `channel` of `ch`: its answers
    /// from the fused path where the wiring made one, else from its
    /// response FIFO.
    #[inline]
    pub fn tick_on(
        &mut self,
        now: u64,
        ch: &mut crate::chip::kernel::unit::ChipLinks,
        channel: crate::chip::kernel::unit::Channel,
    ) -> Activity {
        let requests = &mut ch.mem_requests[channel];
        match &mut ch.answers[channel] {
            Some(fused) => self.tick(now, requests, fused),
            None => self.tick(now, requests, &mut ch.mem_responses[channel]),
        }
    }

    /// One cycle: take memory responses, compute (finish and start steps),
    /// then send at most one memory request.
    pub fn tick(
        &mut self,
        now: u64,
        requests: &mut Fifo<MemRequest>,
        responses: &mut impl AnswerSource,
    ) -> Activity {
        let mut activity = Activity::default();
        let mut busy_pipelines = 0;
        responses.take_all(now, |id| {
            activity.moved = true;
            let i = (id & ((1 << CONTEXT_BITS) - 1)) as u32;
            self.latency.arrive(id, now);
            let c = &mut self.contexts[i as usize];
            c.outstanding -= 1;
            if c.outstanding == 0 && c.issue_at >= c.issue_end {
                c.phase = Phase::Computing;
                self.waiting -= 1;
                self.queues.ready[self.pipeline_of[i as usize] as usize].push_back(i);
            }
        });
        for (p, running) in self.computing.iter_mut().enumerate() {
            if running.until <= now {
                let i = running.context;
                *running = Computing::NONE;
                activity.moved = true;
                let c = &mut self.contexts[i as usize];
                if c.next < c.steps.len() {
                    c.next += 1;
                    self.stats.steps += 1;
                } else {
                    c.final_done = true;
                }
                self.queues
                    .advance(&mut self.contexts, self.line_bytes, i, p);
            }
            if running.is_free()
                && let Some(i) = self.queues.ready[p].pop_front()
            {
                let c = &self.contexts[i as usize];
                let cycles = match c.steps.get(c.next) {
                    Some(step) => self.step_cycles[step.kind_bits()],
                    None => c.final_cycles,
                };
                *running = Computing {
                    context: i,
                    until: now + cycles.max(1) as u64,
                };
                activity.moved = true;
            }
            if !running.is_free() {
                busy_pipelines += 1;
                activity.computed = true;
            }
        }
        self.stats.pipeline_busy_cycles += busy_pipelines;
        self.last_busy_pipelines = busy_pipelines;
        for _ in 0..self.computing.len() {
            let Some(i) = self.queues.issuing.front() else {
                break;
            };
            if requests.is_full() {
                break;
            }
            // The id carries the cycle it was sent in (for its latency) and
            // the context (for its answer).
            let id = (now << CONTEXT_BITS) | i as u64;
            let c = &mut self.contexts[i as usize];
            let step = c.steps[c.next];
            requests
                .push(
                    now,
                    MemRequest {
                        id,
                        address: c.issue_at,
                        bytes: self.line_bytes as u32,
                        kind: step.kind(),
                        write: false,
                    },
                )
                .expect("checked not full");
            self.stats.memory_requests += 1;
            activity.moved = true;
            if c.outstanding == 0 {
                self.waiting += 1;
            }
            c.outstanding += 1;
            c.issue_at += self.line_bytes;
            if c.issue_at >= c.issue_end {
                c.phase = Phase::Waiting;
                self.queues.issuing.pop_front();
            }
        }
        activity
    }

    pub fn pipelines(&self) -> usize {
        self.computing.len()
    }

    /// The probe of the unit this engine is, in `states`: its pipeline use
    /// and the records it read.
    pub fn probe(&self, states: StateCounts) -> Probe {
        Probe {
            states,
            pipeline: Some((self.stats.pipeline_busy_cycles, self.pipelines() as u64)),
            busy_pipelines: Some(self.last_busy_pipelines), // waveform hook
            records_read: Some(self.stats.steps),
            demand_bytes: Some(self.stats.demand_bytes),
            ..Probe::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::messages::MemResponse;
    use std::collections::VecDeque;

    /// Work per record: 2 cycles on a 12-byte tile pixel, 3 on an 80-byte
    /// BVH node.
    fn cycles(pixel: u32, node: u32) -> [u32; 5] {
        let mut c = [1; 5];
        c[DataKind::TileData as usize] = pixel;
        c[DataKind::BvhNode as usize] = node;
        c
    }

    /// An engine wired to a mock memory that answers every request exactly
    /// `latency` cycles after it could first be read.
    fn run_engine(
        engine: &mut Engine<u32>,
        latency: u64,
        until_done: usize,
    ) -> (u64, Vec<(u64, u32)>) {
        let mut req = Fifo::new("req", 4);
        let mut resp = Fifo::new("resp", 64);
        let mut pending: VecDeque<(u64, u64)> = VecDeque::new();
        let mut finished = Vec::new();
        for now in 0..10_000 {
            while let Some(&(at, id)) = pending.front() {
                if at > now {
                    break;
                }
                pending.pop_front();
                resp.push(now, MemResponse { id }).unwrap();
            }
            engine.tick(now, &mut req, &mut resp);
            while let Some(r) = engine.take_done(0) {
                finished.push((now, r));
            }
            while let Some(r) = req.pop(now) {
                pending.push_back((now + latency, r.id));
            }
            if finished.len() == until_done {
                return (now, finished);
            }
        }
        panic!("engine did not finish");
    }

    #[test]
    fn one_job_has_exact_timing() {
        let mut e: Engine<u32> = Engine::new(1, 1, 64, 1, cycles(2, 3));
        // Two steps: a 12-byte record (one line) and an 80-byte one at 48
        // (two lines), 2 and 3 cycles of work; 5 cycles of final work.
        let steps = vec![
            Step::new(0, DataKind::TileData),
            Step::new(48, DataKind::BvhNode),
        ];
        e.start(steps, 5, 0, 7);
        let (_, finished) = run_engine(&mut e, 10, 1);
        // Cycle 0: request line 0 (visible to memory at 1); memory answers at
        // 11, seen at 12; compute 12..14. Cycle 14: request line 0, 15:
        // line 64; answers seen at 26 and 27; compute 27..30; final 30..35.
        assert_eq!(finished, vec![(35, 7)]);
        assert_eq!(e.stats.steps, 2);
        assert_eq!(e.stats.memory_requests, 3);
        assert_eq!(e.stats.pipeline_busy_cycles, 2 + 3 + 5);
    }

    #[test]
    fn contexts_hide_latency_on_one_pipeline() {
        let job = || vec![Step::new(0, DataKind::TileData); 10];
        let mut single: Engine<u32> = Engine::new(1, 1, 64, 1, cycles(4, 1));
        for k in 0..4 {
            single.start(job(), 0, 0, k);
            run_engine(&mut single, 20, 1);
        }
        let mut multi: Engine<u32> = Engine::new(1, 4, 64, 1, cycles(4, 1));
        for k in 0..4 {
            multi.start(job(), 0, 0, k);
        }
        let (cycles, finished) = run_engine(&mut multi, 20, 4);
        assert_eq!(finished.len(), 4);
        // Alone, each step costs a round trip plus its work (about 26 cycles);
        // four contexts overlap their waits.
        assert!(cycles < 2 * 10 * 26, "{cycles}");
        assert_eq!(multi.stats.pipeline_busy_cycles, 4 * 10 * 4);
    }
}
