//! `report.md`: the timing report as tables a person reads.

use super::numbers::Report;
use crate::table::Table;

impl Report {
    /// The report as tables a person reads.
    pub fn to_markdown(&self, scene: &str) -> String {
        let pct = |x: f64| format!("{:.1}%", 100.0 * x);
        let chip = |c: Option<u32>| c.map(|c| c.to_string()).unwrap_or_else(|| "-".into());
        let opt = |x: Option<u64>| x.map(|x| x.to_string()).unwrap_or_else(|| "-".into());
        let mut s = format!("# pmsim timing report: {scene}\n\n");
        s += &format!(
            "{} cycles at {} GHz = **{:.3} ms** per frame on {} chip(s).\n\n",
            self.cycles, self.clock_ghz, self.frame_time_ms, self.chips
        );
        s += &format!("**Bottleneck:** {}\n\n", self.bottleneck.summary);
        if let Some(note) = &self.bottleneck.latency {
            s += &format!("{note}\n\n");
        }

        s += "## Units (fractions of all cycles)\n\n";
        let mut units = Table::new([
            "chip",
            "unit",
            "busy",
            "starved",
            "blocked",
            "mem_wait",
            "idle",
            "pipelines used",
        ]);
        for u in &self.units {
            units.row([
                chip(u.chip),
                u.name.to_string(),
                pct(u.busy),
                pct(u.starved),
                pct(u.blocked),
                pct(u.mem_wait),
                pct(u.idle),
                u.pipeline_utilization
                    .map(pct)
                    .unwrap_or_else(|| "-".into()),
            ]);
        }
        s += &units.markdown();

        s += "\n## Memory\n\n";
        s += &format!(
            "DRAM: {} bytes read, {} written; {:.2} GB/s achieved of {:.2} GB/s peak; bus busy {}.\n\n",
            self.dram.bytes_read,
            self.dram.bytes_written,
            self.dram.achieved_gbps,
            self.dram.peak_gbps,
            pct(self.dram.bus_utilization)
        );
        s += &crate::memory::bytes_by_kind_table(
            &self.demand_bytes_by_kind,
            &self.dram.bytes_by_kind,
        )
        .markdown();
        s += &format!(
            "\nPhoton-map demand per photon gather: {:.0} bytes.\n\n",
            self.demand_bytes_per_gather
        );
        let mut requesters = Table::new(["requester", "bytes"]);
        for (k, b) in &self.dram.bytes_by_unit {
            requesters.row([k.to_string(), b.to_string()]);
        }
        s += &requesters.markdown();
        s += "\n";
        let mut caches = Table::new(["chip", "cache", "KiB", "hits", "misses", "hit rate"]);
        for c in &self.caches {
            caches.row([
                c.chip.to_string(),
                c.name.to_string(),
                c.size_kib.to_string(),
                c.hits.to_string(),
                c.misses.to_string(),
                pct(c.hit_rate),
            ]);
        }
        s += &caches.markdown();

        s += "\n## Latencies\n\n";
        s += "In cycles, from a request's send to its answer (`docs/report-format.md`, `latencies`).\n\n";
        let mut latencies = Table::new([
            "chip", "unit", "what", "count", "mean", "p50", "p90", "p99", "max",
        ]);
        for l in &self.latencies {
            let m = &l.summary;
            latencies.row([
                chip(l.chip),
                l.name.to_string(),
                l.of.to_string(),
                m.count.to_string(),
                format!("{:.1}", m.mean_cycles),
                m.p50_cycles.to_string(),
                m.p90_cycles.to_string(),
                m.p99_cycles.to_string(),
                m.max_cycles.to_string(),
            ]);
        }
        s += &latencies.markdown();

        s += "\n## On-chip storage\n\n";
        s += "Bytes are entries times the entry sizes of `docs/architecture.md`; peak and mean over the run.\n\n";
        let mut storage = Table::new([
            "chip",
            "unit",
            "buffer",
            "entry bytes",
            "capacity bytes",
            "peak bytes",
            "mean bytes",
        ]);
        for u in &self.storage {
            let buffers = u.buffers.iter().map(|b| {
                (
                    b.name,
                    opt(b.entry_bytes),
                    b.capacity_bytes,
                    b.peak_bytes,
                    b.mean_bytes,
                )
            });
            let all = (
                "**all**",
                String::new(),
                u.capacity_bytes,
                u.peak_bytes,
                u.mean_bytes,
            );
            for (name, entry, capacity, peak, mean) in buffers.chain([all]) {
                storage.row([
                    u.chip.to_string(),
                    u.unit.to_string(),
                    name.to_string(),
                    entry,
                    opt(capacity),
                    peak.to_string(),
                    format!("{mean:.0}"),
                ]);
            }
        }
        s += &storage.markdown();

        s += "\n## FIFOs\n\n";
        let mut fifos = Table::new([
            "chip",
            "FIFO",
            "capacity",
            "width [B/cycle]",
            "link busy",
            "pushes",
            "mean occupancy",
            "max",
            "peak bytes",
            "full",
        ]);
        for f in &self.fifos {
            let width = if f.width_bytes == 0 {
                "-".to_string()
            } else {
                f.width_bytes.to_string()
            };
            fifos.row([
                f.chip.to_string(),
                f.name.to_string(),
                f.capacity.to_string(),
                width,
                f.link_busy.map(pct).unwrap_or_else(|| "-".into()),
                f.pushes.to_string(),
                format!("{:.2}", f.mean_occupancy),
                f.max_occupancy.to_string(),
                f.peak_bytes.to_string(),
                pct(f.full_fraction),
            ]);
        }
        s += &fifos.markdown();

        let w = &self.work;
        s += "\n## Work\n\n";
        let mut work = Table::new([
            "eye rays",
            "shadow rays",
            "final-gather rays",
            "caustic gathers",
            "importance gathers",
            "indirect gathers",
            "records",
            "interpolated",
        ]);
        work.row(
            [
                w.eye_rays,
                w.shadow_rays,
                w.final_gather_rays,
                w.caustic_gathers,
                w.importance_gathers,
                w.indirect_gathers,
                w.irradiance_records,
                w.interpolated_points,
            ]
            .map(|n| n.to_string()),
        );
        s += &work.markdown();
        s += &format!(
            "\nHashed reordering: {} full-queue drains, {} partial drains, at most {} gathers queued.\n",
            self.reorder.full_drains, self.reorder.partial_drains, self.reorder.max_hash_entries
        );
        s
    }
}
