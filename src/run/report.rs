//! `report.json`, the one file every tool reads of a run: its typed
//! top-level struct [`RunReport`], its version ([`SCHEMA_VERSION`]) and its
//! JSON Schema ([`json_schema`], committed as `docs/report.schema.json`;
//! every field is described in `docs/report-format.md`).
//!
//! Sweeps, `pmsim compare` and users' notebooks key on these field names,
//! so a change to them is a change of format: it raises [`SCHEMA_VERSION`]
//! and regenerates the committed schema (a test keeps the two equal).

use schemars::JsonSchema;
use serde::Serialize;

use crate::chip::observers::utilization::Report as ChipReport;
use crate::invariants::Invariants;
use crate::memsim::MemoryReport;
use crate::render::functional::Work;
use crate::run::provenance::Provenance;

/// The version of the `report.json` format: raised whenever a field is
/// renamed, removed or changes its meaning or unit (adding a field raises
/// it too, so a reader can tell which fields to expect).
pub const SCHEMA_VERSION: u32 = 3;

/// Where the committed schema lives, relative to the repository.
pub const SCHEMA_PATH: &str = "docs/report.schema.json";

/// A run's `report.json`.
///
/// Its keys are written in alphabetical order at every level, so two
/// reports diff line by line.
#[derive(Clone, Debug, Serialize, JsonSchema)]
#[schemars(
    title = "pmsim report.json",
    description = "What one `pmsim run` measured; every field is described in docs/report-format.md."
)]
pub struct RunReport {
    /// The version of this format ([`SCHEMA_VERSION`]); a reader checks it
    /// before it trusts the field names.
    pub schema_version: u32,
    /// The scene's name (its folder name, `cornell` for the embedded box).
    pub scene: String,
    pub image: ImageSummary,
    /// What the algorithm did, counted by the functional code every mode runs.
    pub work: Work,
    pub provenance: Provenance,
    /// The run reached its end and every invariant held; `false` for a run
    /// stopped by a watchdog or an interrupt (see `stopped`) or that broke an
    /// invariant: its counts are what was counted so far, and it has no image.
    pub complete: bool,
    pub invariants: Invariants,
    /// Why the run stopped early, e.g. `--max-cycles reached at cycle 5000`
    /// or `interrupted at cycle 5000`; absent for a run that reached its end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// Functional mode: the on-chip reorder storage the frame needed, against
    /// `reorder.storage_kib` (memory mode reports it among its own fields,
    /// timing mode per buffer under `storage`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reorder_storage: Option<crate::render::reorder::ReorderStorage>,
    /// `mode` and what that mode measured.
    #[serde(flatten)]
    pub results: ModeResults,
}

/// The rendered image, in brief (the pixels are in `image.exr`).
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ImageSummary {
    /// [pixels]
    pub width: u32,
    /// [pixels]
    pub height: u32,
    /// Mean linear radiance of the red, green and blue channels.
    pub mean_rgb: [f64; 3],
    /// A 64-bit FNV-1a hash of the pixels' f32 bits, hex: equal digests are
    /// the same image to the bit.
    pub digest: String,
}

/// The mode a run was made in, and the report of that mode, whose fields
/// sit beside the others at the top level of `report.json`.
#[derive(Clone, Debug, Serialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "lowercase")]
pub enum ModeResults {
    /// The cycle-level chip model: the chip report.
    Timing(Box<ChipReport>),
    /// The untimed renderer: nothing beyond the common fields.
    Functional,
    /// The order-only memory model: its caches and DRAM traffic.
    Memory(Box<MemoryReport>),
}

impl ModeResults {
    pub fn mode_name(&self) -> &'static str {
        match self {
            ModeResults::Timing(_) => "timing",
            ModeResults::Functional => "functional",
            ModeResults::Memory(_) => "memory",
        }
    }
}

impl RunReport {
    /// `report.json`'s text: pretty JSON, keys in alphabetical order, and a
    /// final newline.
    pub fn to_json_text(&self) -> String {
        // Through a `Value`, whose maps are sorted: the order of the keys is
        // that of the names, not of the struct fields, as it always was. The
        // chip report's `work` is the run's (`RunReport::work`), so the one
        // key the flattening writes twice keeps one value.
        let value = serde_json::to_value(self).expect("report serialises");
        serde_json::to_string_pretty(&value).expect("report serialises") + "\n"
    }
}

/// The JSON Schema of `report.json` (draft 2020-12), generated from
/// [`RunReport`], as `docs/report.schema.json` holds it.
pub fn json_schema() -> String {
    let schema = schemars::schema_for!(RunReport);
    let value = serde_json::to_value(&schema).expect("schema serialises");
    serde_json::to_string_pretty(&value).expect("schema serialises") + "\n"
}
