//! The memory-mode report: its numbers (merged into `report.json`) and its Markdown.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::render::reorder::ReorderStorage;
use crate::table::Table;

/// One cache's line in the report.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryCacheReport {
    pub name: &'static str,
    pub size_kib: u64,
    /// Line lookups (a record spanning two lines is two).
    pub accesses: u64,
    pub hits: u64,
    pub misses: u64,
    pub hit_rate: f64,
    /// [bytes] Asked of the level below: misses times the line.
    pub bytes_below: u64,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryDramReport {
    pub bytes_read: u64,
    pub bytes_written: u64,
    pub bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes/gather] Photon-map DRAM bytes per photon gather.
    pub bytes_per_gather: f64,
}

/// The memory-mode report (merged into `report.json`).
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryReport {
    pub order: &'static str,
    /// [bytes] What the algorithm asked of memory, by kind, before any cache.
    pub demand_bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes/gather] Photon-map demand bytes per photon gather.
    pub demand_bytes_per_gather: f64,
    pub caches: Vec<MemoryCacheReport>,
    pub dram: MemoryDramReport,
    /// [bytes] The hashed-reordering queues' storage (their part of
    /// `reorder.storage_kib`, or hash queues × depth × 64 bytes; one queue
    /// when the order hashes nothing).
    pub reorder_storage_bytes: u64,
    /// The reorder buffers (direction-binned rays, hashed queues): peak and
    /// mean bytes against the budget.
    pub reorder_storage: ReorderStorage,
    /// Gathers held at once for reordering beyond a tile (the Hilbert
    /// order holds the whole frame's), and their bytes.
    pub held_gathers: u64,
    pub held_gather_bytes: u64,
}

impl MemoryReport {
    /// [bytes] Photon-map (kd nodes and photon records) bytes that reached DRAM.
    pub fn photon_map_dram_bytes(&self) -> u64 {
        self.dram.bytes_by_kind["kd_node"] + self.dram.bytes_by_kind["photon_record"]
    }

    /// The report as tables a person reads.
    pub fn to_markdown(&self, scene: &str) -> String {
        let mut s = format!("# pmsim memory report: {scene}\n\n");
        s += &format!(
            "Order `{}`: the functional renderer's reads, one query after another, through the \
             caches (no clock).\n\n",
            self.order
        );
        s += &crate::memory::bytes_by_kind_table(
            &self.demand_bytes_by_kind,
            &self.dram.bytes_by_kind,
        )
        .markdown();
        s += &format!(
            "\nPer photon gather: {:.0} bytes of photon map asked for, {:.1} bytes from DRAM.\n\n",
            self.demand_bytes_per_gather, self.dram.bytes_per_gather
        );
        let mut caches = Table::new(["cache", "KiB", "line lookups", "hits", "misses", "hit rate"]);
        for c in &self.caches {
            caches.row([
                c.name.to_string(),
                c.size_kib.to_string(),
                c.accesses.to_string(),
                c.hits.to_string(),
                c.misses.to_string(),
                format!("{:.1}%", 100.0 * c.hit_rate),
            ]);
        }
        s += &caches.markdown();
        let st = &self.reorder_storage;
        s += &format!(
            "\nReorder storage (budget {}): direction-binned rays peak {} bytes, mean {:.0}; \
             hashed queues peak {} bytes, mean {:.0}.\n",
            st.budget_bytes
                .map_or("unset".to_string(), |b| format!("{b} bytes")),
            st.binned_rays.peak_bytes,
            st.binned_rays.mean_bytes,
            st.hash_queues.peak_bytes,
            st.hash_queues.mean_bytes
        );
        if self.held_gathers > 0 {
            s += &format!(
                "\nThe Hilbert sort held {} gathers ({} bytes) at once.\n",
                self.held_gathers, self.held_gather_bytes
            );
        }
        s
    }
}
