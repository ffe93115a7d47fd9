//! The photon gatherer's unit tests.

use super::*;
use crate::chip::testing::MockMemory;
use crate::config::ConfigBuilder;
use crate::memory::TouchLog;
use crate::photon::trace_photon_maps;
use crate::render::eye::trace_eye;
use crate::scene::load_embedded_cornell;

const LATENCY: u64 = 7;

/// One importance gather through a gatherer with one engine and one
/// context, wired to mock FIFOs and a memory that answers every request
/// `LATENCY` cycles after it sees it: the state counts are exact.
#[test]
fn one_gather_has_exact_state_counts() {
    let scene = load_embedded_cornell().unwrap();
    let mut b = ConfigBuilder::new();
    for s in [
        "photons.global=500",
        "photons.caustic=0",
        "gather.importance_k=16",
        "gatherer.engines=1",
        "gatherer.gathers_per_engine=1",
        "gatherer.node_cycles=1",
        "gatherer.photon_cycles=2",
        "gatherer.setup_cycles=3",
    ] {
        b.set(s).unwrap();
    }
    let config = b.build().unwrap();
    let maps = trace_photon_maps(&scene, &config.photons, config.seed);
    let world = World::new(&scene, &maps, &config);
    let at = trace_eye(
        &scene,
        8,
        8,
        4,
        4,
        0,
        1,
        8,
        1,
        &mut crate::memory::NoObserver,
    )
    .point
    .expect("the centre of the Cornell box hits the back wall");

    // What the gather reads, and so the exact timeline (see engine.rs):
    // a step of `l` lines waits `l + LATENCY + 1` cycles, then computes.
    let mut log = TouchLog::default();
    let r = &world.resolved;
    importance_gather(
        &maps.global,
        &at,
        16,
        r.max_radius,
        r.ravg_range,
        (4, 8),
        &mut KnnScratch::default(),
        &mut log,
    );
    let line = config.memory.line_bytes as u64;
    let (mut wait, mut work) = (1u64, 3u64); // the cycle it starts; the setup
    for &(kind, index) in &log.touches {
        let a = world.layout.address(kind, index, MapRegion::Global);
        let lines = (a + kind.record_bytes() as u64 - 1) / line - a / line + 1;
        wait += lines + LATENCY + 1;
        work += if kind == DataKind::KdNode { 1 } else { 2 };
    }

    let mut g = Gatherer::new(&world, 0, 0);
    let mut links = Links::single_chip(4, 1);
    let mut memory = MockMemory::new(LATENCY);
    links.chips[0]
        .importance_gathers
        .push(
            0,
            HitGather {
                id: 1,
                slot: 0,
                point: 0,
                pixel: 0,
                kind: HitGatherKind::Importance,
                at,
            },
        )
        .unwrap();
    let mut sent_at = None;
    for now in 1..100_000 {
        memory.tick(&mut g, now, &mut links, &world);
        let ch = &mut links.chips[0];
        if ch.gather_results.pop(now).is_some() {
            sent_at = Some(now);
            break;
        }
    }
    let sent_at = sent_at.expect("the gather finished");
    let s = g.core().states.counts;
    // Busy: the work, the cycle it accepted the gather (cycle 1, which
    // would otherwise wait on its first request) and the cycle it sent
    // the result. Starved: the next one, in which the mock reads it
    // after the gatherer ticked. Never blocked or idle.
    assert_eq!(s.mem_wait, wait - 1);
    assert_eq!(s.busy, work + 2);
    assert_eq!(s.starved, 1);
    assert_eq!((s.blocked, s.idle), (0, 0));
    assert_eq!(s.total(), sent_at, "ticked in cycles 1..=sent_at");
    assert_eq!(g.stats.importance_gathers, 1);
    assert_eq!(g.engine_stats().steps, log.touches.len() as u64);
}

/// The order in which a gatherer with one context serves two gathers
/// waiting in each of its three queues, under `policy`: results come
/// out in the order the gathers started.
fn service_order(policy: &str) -> Vec<&'static str> {
    let arbitration = format!("gatherer.arbitration={policy}");
    let bench = crate::chip::testing::Bench::new(&[
        "gatherer.engines=1",
        "gatherer.gathers_per_engine=1",
        // One hash queue of one entry: each secondary hit fills it, so
        // an indirect gather is ready whenever one has arrived.
        "reorder.hash_queues=1",
        "reorder.queue_depth=1",
        &arbitration,
    ]);
    let world = bench.world();
    let at = trace_eye(
        &bench.scene,
        8,
        8,
        4,
        4,
        0,
        1,
        8,
        1,
        &mut crate::memory::NoObserver,
    )
    .point
    .expect("the centre of the Cornell box hits the back wall");
    let mut links = Links::single_chip(4, 1);
    let ch = &mut links.chips[0];
    for id in 0..2 {
        for kind in [HitGatherKind::Caustic, HitGatherKind::Importance] {
            let g = HitGather {
                id: 10 * id + kind as u64,
                slot: 0,
                point: 0,
                pixel: 0,
                kind,
                at,
            };
            let queue = match kind {
                HitGatherKind::Caustic => &mut ch.caustic_gathers,
                HitGatherKind::Importance => &mut ch.importance_gathers,
            };
            queue.push(0, g).unwrap();
        }
        let hit = SecondaryHit {
            id: 100 + id,
            slot: 0,
            pixel: 0,
            point: 0,
            sample: id as u32,
            weight: crate::math::Color::ONE,
            irradiance_weight: 1.0,
            y: crate::render::final_gather::SecondaryPoint {
                point: at,
                throughput: crate::math::Color::ONE,
            },
            bounce_rays: 0,
        };
        ch.secondary_hits.push(0, hit).unwrap();
    }
    let mut g = Gatherer::new(&world, 0, 0);
    let mut memory = MockMemory::new(LATENCY);
    let mut order = Vec::new();
    for now in 1..100_000 {
        memory.tick(&mut g, now, &mut links, &world);
        let ch = &mut links.chips[0];
        if let Some(r) = ch.gather_results.pop(now) {
            order.push(match r.value {
                GatherValue::Caustic(_) => "caustic",
                GatherValue::Importance(_) => "importance",
            });
        }
        if ch.indirect_results.pop(now).is_some() {
            order.push("indirect");
        }
        if order.len() == 6 {
            break;
        }
    }
    order
}

#[test]
fn the_queue_rule_picks_the_next_queue() {
    // Round-robin: the first ready queue after the one served last, in
    // the order importance, caustic, indirect.
    assert_eq!(
        service_order("round-robin"),
        [
            "importance",
            "caustic",
            "indirect",
            "importance",
            "caustic",
            "indirect"
        ]
    );
    // Priority: importance gathers while any wait, then caustic ones,
    // then the hashed queues.
    assert_eq!(
        service_order("priority"),
        [
            "importance",
            "importance",
            "caustic",
            "caustic",
            "indirect",
            "indirect"
        ]
    );
}
