//! The whole command line as a function, [`main_with`]: the `trilimb` binary calls it
//! with no planners of its own; a user's binary calls it with its [`Registry`] and gets
//! every command (`run`, `suite`, `sweep`, `compare`, ...) with its planners. It parses
//! the arguments, calls the library and maps the outcome to an exit code (0 pass, 1
//! fail, 2 bad input, 3 an output could not be written).

use super::parse;
use crate::plan::registry::{self, Registry};
use clap::builder::PossibleValuesParser;
use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "trilimb",
    version,
    about = "Physics-simulated test bench for a three-limb wall-climbing robot",
    after_help = "Exit codes: 0 pass, 1 fail (also interrupted, timeout), 2 bad input, 3 an output (log, report, stdout) could not be written."
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// The planners a scenario can be run with (`--planner`), as the scenario names them:
/// the built-in ones, `external` and the registered ones.
fn planners() -> PossibleValuesParser {
    PossibleValuesParser::new(registry::names())
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one scenario, judge it and record it: exit 0 pass, 1 fail, 2 bad input, 3 the
    /// log could not be written.
    Run {
        /// Scenario file (worlds/*.toml).
        scenario: PathBuf,
        /// Seed (overrides the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// No progress on stderr.
        #[arg(long, short)]
        quiet: bool,
        /// Where to write the MCAP log [default: logs/<scenario>-s<seed>.mcap]. It may
        /// replace an older log, never an input file or another kind of file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Do not record.
        #[arg(long)]
        no_record: bool,
        /// Wall-clock limit in seconds, loading included: a run still going then ends with
        /// the verdict `timeout`.
        #[arg(long, default_value = "600", value_parser = parse::seconds)]
        max_wall: f64,
        /// Run the scenario's task with this planner instead of its own.
        #[arg(long, value_parser = planners())]
        planner: Option<String>,
        /// Run the scenario's task with an external planner started by this command
        /// line, e.g. "python3 clients/python/examples/reach_and_step.py" (split at white
        /// space; it starts in the current folder; the protocol:
        /// docs/reference/external-protocol.md).
        #[arg(long, value_name = "COMMAND")]
        external: Option<String>,
        /// Serve the run live over the Foxglove WebSocket protocol on HOST:PORT.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<String>,
        /// With --live: simulated seconds per wall-clock second (0: unpaced). Refused
        /// without --live: a run that is not watched live is never paced.
        #[arg(long, default_value_t = 1.0, requires = "live")]
        rate: f64,
        /// With --live: start the run only when a client has subscribed, or after SECONDS
        /// [default when given without a number: 60]; the wait does not count against
        /// --max-wall.
        #[arg(long, value_name = "SECONDS", num_args = 0..=1, default_missing_value = "60", value_parser = parse::seconds)]
        wait_for_client: Option<f64>,
    },
    /// Print the robot model, or with --fk the world pose of every link per configuration.
    Model {
        /// Sidecar file of the model.
        #[arg(default_value = "models/three_limb.toml")]
        model: PathBuf,
        /// JSON list of {"name", "q": {joint: angle in rad}, "base": {"xyz" in m, "wxyz"}}.
        #[arg(long)]
        fk: Option<PathBuf>,
    },
    /// Run a reach scenario with several planners and seeds and compare them (progress on
    /// stderr, the table or JSON on stdout). SIGINT or SIGTERM stops it: the table of the
    /// runs that finished is still written, exit 1.
    Compare {
        /// Scenario file with a reach task ([task.reach]).
        scenario: PathBuf,
        /// Comma-separated planners of a reach task, or VSGA ablations (vsga-no-abandon,
        /// vsga-no-expectation, vsga-no-repopulate, vsga-no-adaptive, vsga-no-rules,
        /// vsga-rules-only-fitness4, vsga-only-RULE, vsga-keep-elite).
        #[arg(
            long,
            default_value = "progressive_ga,vsga",
            value_delimiter = ',',
            value_parser = PossibleValuesParser::new(crate::batch::compare::variant_names())
        )]
        planners: Vec<String>,
        /// Run on the model alone: the real executor with ideal tracking, no physics (no
        /// cup can be lost); judged on reaching the target without touching an obstacle.
        #[arg(long)]
        kinematic: bool,
        /// Factor on the cups' holding limits (pull-off, shear, peel), so that stance-cup
        /// physics does not decide the comparison (0.001 to 1000).
        #[arg(long, default_value = "1", value_parser = parse::scale)]
        cup_limit_scale: f64,
        /// Seeds FIRST..=LAST (both included), or one seed.
        #[arg(long, default_value = "0..=9", value_parser = parse::seed_range)]
        seeds: (u64, u64),
        /// One JSON object (summary per planner, every run) instead of the table.
        #[arg(long)]
        json: bool,
        /// The planner `external` of --planners: started by this command
        /// line, e.g. "python3 clients/python/examples/reach_and_step.py" (split at white
        /// space; it starts in the current folder; the protocol:
        /// docs/reference/external-protocol.md).
        #[arg(long, value_name = "COMMAND")]
        external: Option<String>,
    },
    /// Run every scenario of a folder in parallel: a table (or --json lines) and a JUnit
    /// report; exit 0 only if every scenario passes, 2 if one is bad input, 3 if a log or
    /// the report cannot be written (a run whose log fails stops at its next control
    /// tick), else 1.
    Suite {
        /// Folder of scenario files.
        #[arg(default_value = "worlds")]
        dir: PathBuf,
        /// One JSON line per scenario instead of the table.
        #[arg(long)]
        json: bool,
        /// Also write a JUnit XML report here. It may replace an older report, never a
        /// file the suite reads or another kind of file.
        #[arg(long)]
        junit: Option<PathBuf>,
        /// Worker threads [default: one per core].
        #[arg(long, value_parser = parse::threads)]
        threads: Option<usize>,
        /// Do not record.
        #[arg(long)]
        no_record: bool,
        /// Wall-clock limit per scenario in seconds.
        #[arg(long, default_value = "600", value_parser = parse::seconds)]
        max_wall: f64,
    },
    /// Randomised runs of one scenario in parallel (each seed draws its own [randomize]
    /// values): success rate with a 95% Wilson interval, failure reasons, distributions.
    /// Exit 0 every run passed, 1 one failed or was interrupted, 2 bad input, 3 a log or
    /// stdout could not be written.
    Sweep {
        /// Scenario file (worlds/sweeps/*.toml have [randomize]).
        scenario: PathBuf,
        /// Number of runs: seeds SEED..=SEED+RUNS-1.
        #[arg(long, default_value = "100", value_parser = parse::runs)]
        runs: u64,
        /// First seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Run the scenario's task with this planner instead of its own.
        #[arg(long, value_parser = planners())]
        planner: Option<String>,
        /// Run the scenario's task with an external planner started by this command
        /// line, e.g. "python3 clients/python/examples/reach_and_step.py" (split at white
        /// space; it starts in the current folder; the protocol:
        /// docs/reference/external-protocol.md).
        #[arg(long, value_name = "COMMAND")]
        external: Option<String>,
        /// Run only shard I of N: the runs whose index is I mod N [default: from
        /// SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with
        /// TRILIMB_SHARDS].
        #[arg(long, value_name = "I/N", value_parser = parse::shard)]
        shard: Option<(u64, u64)>,
        /// Worker threads [default: one per core].
        #[arg(long, value_parser = parse::threads)]
        threads: Option<usize>,
        /// One JSON result line per run on stdout, written as runs finish, in seed order
        /// (the report goes to stderr).
        #[arg(long)]
        json: bool,
        /// Which runs keep their MCAP log.
        #[arg(long, value_enum, default_value = "failing")]
        record: crate::batch::sweep::RecordMode,
        /// Wall-clock limit per run in seconds.
        #[arg(long, default_value = "600", value_parser = parse::seconds)]
        max_wall: f64,
        /// Repeat the runs for each value of a scenario key: KEY=FROM:TO:STEP or KEY=V1,V2,...
        /// (e.g. perception.latency=0:0.8:0.1).
        #[arg(long)]
        vary: Option<String>,
        /// Also draw the sweep's figures (PNG and SVG) into this folder (refused if it
        /// exists as a file).
        #[arg(long, value_name = "DIR")]
        report: Option<PathBuf>,
    },
    /// Draw the figures of a run's MCAP log or of a sweep's result lines (PNG and SVG).
    Report {
        /// An MCAP log or a sweep's JSON lines (`sweep --json`).
        input: PathBuf,
        /// Folder for the figures (default: reports/<input name>); created if missing, and
        /// refused if it exists as a file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Merge sweep result files (JSON lines of `sweep --json`, e.g. one per shard) into the
    /// report one unsharded sweep gives. Exit 0 every run passed, 1 one failed or was
    /// interrupted, 2 bad input (unreadable, not sweep output, lines of different sweeps, a
    /// seed run twice).
    Merge {
        /// Result files of the shards of one sweep.
        #[arg(required = true, num_args = 1..)]
        results: Vec<PathBuf>,
        /// The merged run lines in seed order on stdout (the report goes to stderr).
        #[arg(long)]
        json: bool,
    },
    /// Summarise a recorded MCAP log: channels, metadata, attachments, verdict. A log cut
    /// short (a killed run's `.partial` file) is reported as not finished, with everything
    /// in its whole chunks: exit 0. Exit 2 if it is not a regular file, larger than 1 GiB,
    /// not an MCAP file, or damaged (a record that is whole but does not read).
    Inspect {
        /// The .mcap file.
        log: PathBuf,
        /// The summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print a generated page of the book's Reference (docs/reference/) on stdout.
    #[command(hide = true)]
    Docs {
        /// Which page.
        page: DocsPage,
    },
    /// Check a command line against this parser without running it (the book's test of
    /// commands marked long-running): exit 0 if it parses, 2 with clap's error if not.
    #[command(hide = true)]
    ParseArgs {
        /// The command line after `trilimb`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// The generated pages of `docs/reference/` (`trilimb docs PAGE`).
#[derive(Clone, Copy, ValueEnum)]
enum DocsPage {
    /// docs/reference/cli.md: every command and option, from this parser.
    Cli,
    /// docs/reference/planner-parameters.md: the planners' parameter tables.
    PlannerParameters,
    /// docs/reference/channels.md: every log channel with its schema.
    Channels,
}

/// Runs the command line of this process's arguments with `planners` beside the
/// built-in ones, and returns its exit code. Once per process.
pub fn main_with(planners: Registry) -> ExitCode {
    if let Err(e) = registry::install(planners) {
        say!("error: {e}");
        return ExitCode::from(super::EXIT_BAD_INPUT);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let command_line = || std::env::args().collect::<Vec<_>>().join(" ");
    let code = match cli.command {
        Cmd::Run {
            scenario,
            seed,
            quiet,
            out,
            no_record,
            max_wall,
            planner,
            external,
            live,
            rate,
            wait_for_client,
        } => crate::cli::run(&crate::cli::RunArgs {
            scenario,
            seed,
            progress: !quiet,
            out,
            record: !no_record,
            command_line: command_line(),
            max_wall,
            planner,
            external,
            live,
            rate,
            wait_for_client,
        }),
        Cmd::Suite {
            dir,
            json,
            junit,
            threads,
            no_record,
            max_wall,
        } => crate::cli::suite(&crate::cli::SuiteArgs {
            dir,
            json,
            junit,
            threads,
            record: !no_record,
            max_wall,
            command_line: command_line(),
        }),
        Cmd::Sweep {
            scenario,
            runs,
            seed,
            planner,
            external,
            shard,
            threads,
            json,
            record,
            max_wall,
            vary,
            report,
        } => crate::cli::sweep(&crate::cli::SweepArgs {
            scenario,
            runs,
            seed,
            planner,
            external,
            shard,
            threads,
            json,
            record,
            max_wall,
            command_line: command_line(),
            vary,
            report,
        }),
        Cmd::Report { input, out } => crate::cli::report::report(&input, out.as_deref()),
        Cmd::Merge { results, json } => crate::cli::merge(&results, json),
        Cmd::Inspect { log, json } => crate::cli::inspect(&log, json),
        Cmd::Docs { page } => {
            let text = match page {
                DocsPage::Cli => crate::cli::reference::cli(&Cli::command()),
                DocsPage::PlannerParameters => crate::cli::reference::planner_parameters(),
                DocsPage::Channels => crate::cli::channels::page(),
            };
            let mut out = crate::cli::Out::default();
            out.print(&text);
            out.finish(crate::cli::EXIT_PASS)
        }
        Cmd::ParseArgs { args } => {
            match Cli::try_parse_from(std::iter::once("trilimb".to_string()).chain(args)) {
                Ok(_) => crate::cli::EXIT_PASS,
                Err(e) if !e.use_stderr() => crate::cli::EXIT_PASS,
                Err(e) => {
                    let _ = e.print();
                    crate::cli::EXIT_BAD_INPUT
                }
            }
        }
        Cmd::Model { model, fk } => crate::cli::model(&model, fk.as_deref()),
        Cmd::Compare {
            scenario,
            planners,
            seeds,
            kinematic,
            cup_limit_scale,
            json,
            external,
        } => crate::cli::compare(
            &scenario,
            &planners,
            seeds,
            crate::batch::compare::CompareOptions {
                kinematic,
                cup_limit_scale,
                stop: None,
            },
            json,
            external.as_deref(),
        ),
    };
    ExitCode::from(code)
}
