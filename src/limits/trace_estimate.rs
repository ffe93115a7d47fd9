//! The trace estimate of a timing run ([`trace_estimate`]): how long it
//! may take and how large its `trace.csv` may grow, before it starts.

use super::deadlock::{
    CHANNEL_CYCLES, dram_line_cycles, final_gather_message_bytes, link_cycles, longest_memory_wait,
    mean_memory_wait,
};
use super::scene::{SceneSize, gather_reads, ray_reads};
use crate::config::Config;
use crate::error::Error;
use crate::memory::DataKind;

/// [fraction] Once a cache's data outgrows it, the share of its requests
/// that miss, besides each line's first miss, is this times
/// `(room / data)^-0.5 (1 - room / data)^2` (`room`: the cache less one
/// way in `ways + 1`, lost to conflicts), for 64-byte or longer lines in a
/// cache of 256 lines or more; times `sqrt(64 / line)` for shorter lines,
/// and [`MISS_SHARE_FEW_LINES`] in place of it for fewer lines. Fitted to
/// the photon cache's miss rates measured at 4 KiB to 1 MiB, 16- to
/// 4096-byte lines, 1 and 8 ways, 32 and 128 final-gather rays and maps
/// of 70,000 and 150,000 photons: the rates fit 0.023 to 0.032 at 64-byte
/// lines with 32 rays a record, 0.015 at the default 128 (the default
/// frame with a 16 KiB photon cache misses 28%, where this gives 45%), up
/// to 0.064 at 16-byte lines, up to 0.059 in caches of 16 lines. A cache
/// that misses more than this is covered by the estimate's other margins
/// (`tests/trace_estimate.rs`).
pub const MISS_SHARE: f64 = 0.025;
/// [fraction] See [`MISS_SHARE`].
pub const MISS_SHARE_FEW_LINES: f64 = 0.05;
/// [pixels] With the irradiance cache on, the share of the hit points
/// taken to be records is this over the image's side (the square root of
/// its pixels), at most 1: the per-tile cache's records grow with the
/// side, not the area. The Cornell box has 83%, 51%, 28% and 14% at 32,
/// 64, 128 and 256 pixels a side (this gives 100%, 75%, 38% and 19%).
pub const RECORD_SHARE_SIDE: f64 = 48.0;

/// How long a timing run may take and how large its `trace.csv` may grow,
/// estimated before it starts: each part is a bound on the cycles its
/// resource or chain adds, and [`TraceEstimate::cycles`] is their sum.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceEstimate {
    /// [cycles] The run's length, at most (the parts' sum).
    pub cycles: u64,
    /// [bytes] `trace.csv`, at most: a row per component every
    /// `sim.trace_interval_cycles` of [`TraceEstimate::cycles`], each as
    /// long as its fields can be ([`crate::chip::observers::trace::size_bound`]).
    pub bytes: u64,
    /// `(what, [cycles])` of each part, largest first.
    pub parts: Vec<(&'static str, u64)>,
}

/// The work of one chip's units, counted for the tiles it renders.
struct ChipWork {
    /// Rays the ray caster traces (segments and shadow rays).
    rays: f64,
    /// Gathers the photon gatherer runs.
    gathers: f64,
    /// [steps] Records the rays read.
    ray_steps: f64,
    /// [steps] Records the gathers read.
    gather_steps: f64,
    /// [cycles] The controller's datapath.
    controller_cycles: f64,
    /// Messages on the busiest link (the final-gather requests).
    link_messages: f64,
    /// Irradiance records (each a large message: its importance result).
    records: f64,
    /// [bytes] The tiles' frame buffers written to DRAM.
    tile_bytes: f64,
}

/// [rays] The segments of a ray: one, or in a scene with mirrors or glass
/// one per specular bounce besides.
fn segments(config: &Config, scene: SceneSize) -> f64 {
    if scene.delta {
        1.0 + config.eye.max_specular_depth as f64
    } else {
        1.0
    }
}

/// `misses` of a cache of `kib` KiB holding `data` bytes, sent
/// `requests` requests: every line once, and then, once the data outgrows
/// the cache, a share of the requests that falls as the cache holds more
/// of it (an envelope of measured miss rates, [`MISS_SHARE_AT_FULL`]).
fn misses(config: &Config, kib: u64, data: f64, requests: f64) -> f64 {
    let m = &config.memory;
    let line = m.line_bytes.max(1) as f64;
    let bytes = kib as f64 * 1024.0;
    let compulsory = (data / line).ceil() + 1.0;
    let ways = m.ways.max(1) as f64;
    let x = bytes * ways / (ways + 1.0) / data.max(1.0);
    let share = if x >= 1.0 {
        0.0
    } else {
        let base = if bytes / line < 256.0 {
            MISS_SHARE_FEW_LINES
        } else {
            MISS_SHARE * (64.0 / line).sqrt().max(1.0)
        };
        (base / x.sqrt()).min(1.0) * (1.0 - x).powi(2)
    };
    (compulsory + share * requests).min(requests)
}

/// [requests/step] The lines a record of `bytes` spans on average.
fn lines_per_record(config: &Config, bytes: u32) -> f64 {
    1.0 + (bytes.max(1) - 1) as f64 / config.memory.line_bytes.max(1) as f64
}

impl ChipWork {
    /// The work of one chip: its share of the tiles (every tile taken to
    /// be full, every sample to hit a surface, a share of them to be
    /// irradiance records ([`RECORD_SHARE_SIDE`]) (all with the cache off), and in a scene with mirrors or glass every segment to bounce
    /// `eye.max_specular_depth` times).
    fn of(config: &Config, scene: SceneSize) -> ChipWork {
        use crate::config::Binning;
        let (w, h) = (config.image.width as u64, config.image.height as u64);
        let side = config.tile.size as u64;
        let tiles = w.div_ceil(side) * h.div_ceil(side);
        let tiles = tiles.div_ceil(config.chips.max(1) as u64) as f64;
        let pixels = (side.min(w) * side.min(h)) as f64;
        let points = pixels * config.eye.samples_per_pixel as f64;
        let segments = segments(config, scene);
        let rays_per_record = config.final_gather.rays as f64;
        let records = if config.irradiance_cache.enabled {
            let side = ((w * h) as f64).sqrt();
            (points * (RECORD_SHARE_SIDE / side).min(1.0)).ceil()
        } else {
            points
        };
        let final_gather = records * rays_per_record;
        let rays = points * (segments + config.direct.shadow_rays as f64) + final_gather * segments;
        let g = &config.gather;
        let (global, caustic) = (config.photons.global, config.photons.caustic);
        let gather_steps = points * gather_reads(g.caustic_k, caustic.max(1)) as f64
            + records * gather_reads(g.importance_k, global) as f64
            + final_gather * gather_reads(g.k, global) as f64;
        let c = &config.controller;
        let cells = (config.importance.table_theta * config.importance.table_phi) as f64;
        let tables =
            crate::render::importance::cell_passes(config.sampling, config.reorder.binning) as f64;
        // A point is compared with at most every record (those before it,
        // then, if not recorded, all of them), and interpolates from at most
        // every record.
        let (comparisons, terms) = if config.irradiance_cache.enabled {
            (
                records * (2.0 * points - records),
                (points - records) * records,
            )
        } else {
            (0.0, 0.0)
        };
        let controller = comparisons * c.decide_cycles_per_comparison as f64
            + records * tables * cells * c.pdf_cycles_per_cell as f64
            + if config.reorder.binning == Binning::BinFirst {
                // One draw a ray, a step for each cell's run of samples
                // and a look at every record in every pass.
                final_gather * c.ray_cycles.max(1) as f64
                    + records
                        * (cells + config.reorder.bins() as f64)
                        * c.cdf_cycles_per_step as f64
            } else {
                // Regenerated bins draw every direction once per bin.
                final_gather
                    * config.reorder.draws_per_direction() as f64
                    * (c.ray_cycles.max(1) as f64
                        + cells.log2().ceil() * c.cdf_cycles_per_step as f64)
            }
            + points * c.resolve_cycles_per_point as f64
            + terms * c.resolve_cycles_per_term as f64
            + points;
        ChipWork {
            rays: rays * tiles,
            gathers: (points + records + final_gather) * tiles,
            ray_steps: rays * ray_reads(scene.triangles) as f64 * tiles,
            gather_steps: gather_steps * tiles,
            controller_cycles: controller * tiles,
            link_messages: final_gather * segments * tiles,
            records: records * tiles,
            tile_bytes: pixels * DataKind::TileData.record_bytes() as f64 * tiles,
        }
    }
}

/// The trace estimate of a timing run of `config` on a scene of `scene`'s
/// size: per chip, the sum of
/// * each engine's pipelines: its records times their cycles (the larger
///   of its two per-record keys), over its pipelines;
/// * each engine's contexts: every record's request, memory wait and
///   cycles, over its contexts (the contexts hide each other's waits);
/// * the controller's datapath, every cost at its worst count;
/// * the busiest memory resource: the DRAM bus, the MSHRs of the caches
///   (each miss holds one for its fill) or the cache ports;
/// * the busiest link;
/// * each tile's chain of dependent work (its eye ray, gathers,
///   final-gather ray and indirect gather, every record a miss), once per
///   `controller.tiles_in_flight` tiles.
pub fn trace_estimate(config: &Config, scene: SceneSize) -> TraceEstimate {
    let work = ChipWork::of(config, scene);
    let m = &config.memory;
    let line = m.line_bytes.max(1) as f64;
    let (r, g) = (&config.ray_caster, &config.gatherer);
    let hit = m.hit_cycles as f64 + CHANNEL_CYCLES;
    // A miss's wait, on average at most; a chain of reads may meet the
    // longest once besides (DRAMsim3: a refresh under way).
    let fill = mean_memory_wait(config) as f64 - m.hit_cycles as f64;
    let miss = hit + fill;
    let worst_once = longest_memory_wait(config).saturating_sub(mean_memory_wait(config)) as f64;
    let link = link_cycles(config, final_gather_message_bytes()) as f64;
    let largest = crate::chip::messages::largest_link_message_bytes(config);
    let record_link = link_cycles(config, largest) as f64;

    // The data each cache holds.
    let ray_data = scene.bvh_nodes as f64 * DataKind::BvhNode.record_bytes() as f64
        + scene.triangles as f64 * DataKind::Triangle.record_bytes() as f64;
    let photon_data = (config.photons.global as f64 + config.photons.caustic as f64)
        * (DataKind::KdNode.record_bytes() + DataKind::PhotonRecord.record_bytes()) as f64;
    let ray_record = DataKind::BvhNode
        .record_bytes()
        .max(DataKind::Triangle.record_bytes());
    let photon_record = DataKind::KdNode
        .record_bytes()
        .max(DataKind::PhotonRecord.record_bytes());
    let ray_requests = work.ray_steps * lines_per_record(config, ray_record);
    let gather_requests = work.gather_steps * lines_per_record(config, photon_record);
    let ray_misses = misses(config, m.ray_cache_kib as u64, ray_data, ray_requests);
    let gather_misses = misses(
        config,
        m.photon_cache_kib as u64,
        photon_data,
        gather_requests,
    );

    // An engine: `(pipelines, its contexts' bound)`.
    let engine = |pipelines: u32,
                  contexts: u32,
                  jobs: f64,
                  steps: f64,
                  step_cycles: u32,
                  job_cycles: u32,
                  requests: f64,
                  misses: f64| {
        let p = pipelines.max(1) as f64;
        let compute = steps * step_cycles.max(1) as f64 + jobs * job_cycles as f64;
        let waits = requests * hit + misses * fill + jobs * 3.0 * link;
        (
            compute / p,
            (compute + waits) / (p * contexts.max(1) as f64),
        )
    };
    let (rc_pipes, rc_contexts) = engine(
        r.pipelines,
        r.rays_per_pipeline,
        work.rays,
        work.ray_steps,
        r.node_cycles.max(r.triangle_cycles),
        r.shade_cycles,
        ray_requests,
        ray_misses,
    );
    let (g_pipes, g_contexts) = engine(
        g.engines,
        g.gathers_per_engine,
        work.gathers,
        work.gather_steps,
        g.node_cycles.max(g.photon_cycles),
        g.setup_cycles,
        gather_requests,
        gather_misses,
    );

    let tile_lines = (work.tile_bytes / line).ceil();
    let dram_misses = ray_misses + gather_misses + tile_lines;
    let bus = dram_misses * dram_line_cycles(config);
    let mshrs = m.mshrs.max(1) as f64;
    // Each cache has its MSHRs; a miss holds one for its fill.
    let mshr = ray_misses.max(gather_misses) * fill / mshrs;
    let ports = (ray_requests.max(gather_requests) + if m.l2_kib > 0 { dram_misses } else { 0.0 })
        / m.cache_ports.max(1) as f64;
    let memory = bus.max(mshr).max(ports);
    let links = work.link_messages * link + work.records * 2.0 * record_link;

    let (w, h) = (config.image.width as u64, config.image.height as u64);
    let side = config.tile.size as u64;
    let tiles = (w.div_ceil(side) * h.div_ceil(side)).div_ceil(config.chips.max(1) as u64);
    let rounds = tiles.div_ceil(config.controller.tiles_in_flight.max(1) as u64) as f64;
    // A tile's dependent chain: each segment of its eye ray, its shadow
    // rays one after another, its three gathers and a final-gather ray's
    // segments, at a wait per record read of `ray_wait` and `gather_wait`.
    let segments = segments(config, scene);
    let gk = &config.gather;
    let chain = |ray_wait: f64, gather_wait: f64| {
        let per_ray = ray_reads(scene.triangles) as f64
            * (lines_per_record(config, ray_record) * ray_wait
                + r.node_cycles.max(r.triangle_cycles) as f64)
            + r.shade_cycles as f64
            + 3.0 * link;
        let per_gather = |k: u32, photons: u32| {
            gather_reads(k, photons.max(1)) as f64
                * (lines_per_record(config, photon_record) * gather_wait
                    + g.node_cycles.max(g.photon_cycles) as f64)
                + g.setup_cycles as f64
                + 3.0 * link
        };
        per_ray * (2.0 * segments + 1.0)
            + per_gather(gk.caustic_k, config.photons.caustic)
            + per_gather(gk.importance_k, config.photons.global)
            + per_gather(gk.k, config.photons.global)
            + 2.0 * miss
            + worst_once
    };
    // The first tiles find the caches cold: every read misses. The later
    // ones miss as often as the caches' requests do on the whole.
    // The controller decides, draws and resolves each tile on its path.
    let per_tile = work.controller_cycles / tiles.max(1) as f64;
    let cold = chain(miss, miss) + per_tile;
    let warm = chain(
        hit + fill * ray_misses / ray_requests.max(1.0),
        hit + fill * gather_misses / gather_requests.max(1.0),
    ) + per_tile;

    // The resources work at once: the busiest bounds the run's throughput.
    // The controller's datapath also runs between the tiles in flight.
    let resources = [
        ("the ray caster's pipelines", rc_pipes),
        ("the photon gatherer's pipelines", g_pipes),
        ("the controller's datapath", work.controller_cycles),
        ("the busiest memory resource", memory),
        ("the busiest link", links),
    ];
    let busiest = resources
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("five resources");
    let in_flight = config.controller.tiles_in_flight.max(1) as f64;
    let mut parts = vec![
        busiest,
        ("the ray caster's contexts", rc_contexts),
        ("the photon gatherer's contexts", g_contexts),
        (
            "the controller between tiles in flight",
            work.controller_cycles / in_flight,
        ),
        (
            "each tile's chain of dependent reads",
            cold + warm * (rounds - 1.0),
        ),
    ];
    parts.retain(|p| p.1 > 0.0);
    parts.sort_by(|a, b| b.1.total_cmp(&a.1));
    let parts: Vec<(&'static str, u64)> = parts
        .into_iter()
        .map(|(what, c)| (what, as_cycles(c)))
        .collect();
    let cycles = parts
        .iter()
        .map(|p| p.1)
        .fold(0, u64::saturating_add)
        .max(1);
    TraceEstimate {
        cycles,
        bytes: crate::chip::observers::trace::size_bound(config, cycles),
        parts,
    }
}

/// [cycles] Rounded up, saturating.
fn as_cycles(c: f64) -> u64 {
    if c >= u64::MAX as f64 {
        u64::MAX
    } else {
        c.ceil() as u64
    }
}

/// Refuse a timing run of `config` on a scene of `scene`'s size whose
/// `trace.csv` would outgrow `sim.max_trace_mib` ([`trace_estimate`]),
/// naming the smallest `sim.trace_interval_cycles` that would fit.
pub fn check_trace(config: &Config, scene: SceneSize) -> Result<(), Error> {
    let e = trace_estimate(config, scene);
    let limit = config.sim.max_trace_mib as u64 * (1 << 20);
    if e.bytes > limit {
        let list: Vec<String> = e
            .parts
            .iter()
            .take(3)
            .map(|(what, c)| format!("{c} for {what}"))
            .collect();
        let fix = match fitting_interval(config, e.cycles, limit) {
            Some(interval) => format!(
                "set sim.trace_interval_cycles to at least {interval} or raise sim.max_trace_mib"
            ),
            None => "raise sim.max_trace_mib (no interval fits)".to_string(),
        };
        return Err(Error::Config {
            key: "sim.trace_interval_cycles".into(),
            message: format!(
                "a trace row every {} cycles of a run estimated at up to {} cycles ({}) would \
                 make trace.csv about {} MiB, more than sim.max_trace_mib = {}; {fix}",
                config.sim.trace_interval_cycles,
                e.cycles,
                list.join(", "),
                e.bytes.div_ceil(1 << 20),
                config.sim.max_trace_mib,
            ),
        });
    }
    Ok(())
}

/// The smallest `sim.trace_interval_cycles` at which a run of `config`
/// of `cycles` cycles fits its trace in `limit` bytes, if one does (the
/// size falls as the interval grows, down to one row per component).
fn fitting_interval(config: &Config, cycles: u64, limit: u64) -> Option<u64> {
    let mut c = config.clone();
    let mut fits = |interval: u64| {
        c.sim.trace_interval_cycles = interval;
        crate::chip::observers::trace::size_bound(&c, cycles) <= limit
    };
    let (mut lo, mut hi) = (config.sim.trace_interval_cycles, cycles.max(1));
    if !fits(hi) {
        return None;
    }
    // `lo` does not fit, `hi` does.
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) { hi = mid } else { lo = mid }
    }
    Some(hi)
}
