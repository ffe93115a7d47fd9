//! The `pmsim` command line: it parses the arguments, calls the library
//! (`pmsim::run::execute` for a run) and prints what comes back.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use pmsim::ConfigBuilder;
use pmsim::error::Error;
use pmsim::explore::sensitivity::SensitivityArgs;
use pmsim::explore::sweep::SweepArgs;
use pmsim::run::RunArgs;
use pmsim::run::bench::BenchArgs;

#[derive(Parser)]
#[command(
    name = "pmsim",
    version,
    about = "Simulator of a photon-mapping ray-tracing chip"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene; writes image.exr, image.png, report.json and
    /// config.toml; in timing and memory mode also report.md; in timing mode
    /// also trace.csv and plots/.
    Run(RunArgs),
    /// List the embedded chip presets, or show one's full configuration.
    Presets {
        #[command(subcommand)]
        action: Option<PresetsAction>,
    },
    /// Time pmsim itself: per workload, functional and timing wall time,
    /// their ratio, simulated cycles and memory requests per second, and
    /// peak memory (or, with --frame, photon tracing and one frame in detail).
    Bench(BenchArgs),
    /// Compare two run folders (every report number with its ratio, the
    /// configuration keys that differ, the bottleneck), or an EXR image with
    /// a reference EXR (mean per channel, 8x8-block luminance).
    Compare(pmsim::explore::compare::CompareArgs),
    /// Run every combination of configuration values (`--grid`), one run per
    /// point, then sweep.csv, summary.md and plots.
    Sweep(SweepArgs),
    /// Build sweep.csv and summary.md from any run folders (random designs,
    /// an optimiser's points): a row per folder, the configuration keys that
    /// differ between them as columns.
    Collect(pmsim::explore::collect::CollectArgs),
    /// Rank the resources by the frame time saved when each is made twice as large.
    Sensitivity(SensitivityArgs),
    /// Run one of the bandwidth experiments of docs/results.md: its runs,
    /// a table (results.md) and a plot (NAME.svg) in --out.
    Experiment(pmsim::explore::experiments::ExperimentArgs),
    /// List every configuration key: type, default, unit, allowed values, meaning.
    Keys {
        /// As the Markdown table of docs/config.md.
        #[arg(long)]
        markdown: bool,
    },
}

#[derive(Subcommand)]
enum PresetsAction {
    /// Print a preset's full effective configuration as TOML (every key).
    Show { name: String },
}

fn main() -> ExitCode {
    // Die of a closed pipe as Unix tools do (`pmsim keys | head`), instead
    // of Rust's default: ignore SIGPIPE, then panic in `println!`.
    // SAFETY: first thing in `main`, before any thread or handler exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    pmsim::interrupt::install();
    let result = match cli.command {
        Command::Run(args) => {
            pmsim::run::execute(&args, &pmsim::run::console::Console::new(args.quiet)).map(
                |outcome| {
                    if !args.quiet {
                        print!("{}", outcome.summary());
                    }
                },
            )
        }
        Command::Presets { action: None } => {
            for p in pmsim::config::chip::PRESETS {
                println!("{:<10} {}", p.name, p.summary);
            }
            Ok(())
        }
        Command::Presets {
            action: Some(PresetsAction::Show { name }),
        } => show_preset(&name),
        Command::Compare(args) => pmsim::explore::compare::compare(args),
        Command::Sweep(args) => pmsim::explore::sweep::sweep(args),
        Command::Collect(args) => pmsim::explore::collect::collect(args),
        Command::Sensitivity(args) => pmsim::explore::sensitivity::sensitivity(args),
        Command::Experiment(args) => pmsim::explore::experiments::experiment(args),
        Command::Keys { markdown } => keys(markdown),
        Command::Bench(args) => pmsim::run::bench::bench(args),
    };
    pmsim::fault::report_peak_memory();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pmsim: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn show_preset(name: &str) -> Result<(), Error> {
    let mut builder = ConfigBuilder::new();
    builder.preset(name)?;
    let preset = pmsim::config::chip::preset(name).expect("known after builder.preset");
    print!(
        "# Preset {name}: {}\n# Every key; pass this file to --config to start from it.\n{}",
        preset.summary,
        builder.build()?.to_toml()
    );
    Ok(())
}

fn keys(markdown: bool) -> Result<(), Error> {
    let rows = pmsim::keys::reference().map_err(|message| Error::Config {
        key: "(registry)".into(),
        message,
    })?;
    if markdown {
        print!("{}", pmsim::keys::to_markdown(&rows));
    } else {
        print!("{}", pmsim::keys::to_text(&rows));
    }
    Ok(())
}
