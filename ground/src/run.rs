//! `rrtqx-ground run SCENARIO... [--seeds K] [--jobs N] [--out DIR] [--json]
//! [--shard I/N] [--air-config FILE] [--link zenoh|mavlink] [--view]
//! [--rerun-url URL]`: every scenario × seed 1..=K flown in lockstep, N at a
//! time, each on its own loopback ports, with DIR/<name>-s<seed>/result.json
//! (and the children's logs, the Rerun recording and its PNG figures) per
//! run, a progress bar, and a summary table.
//!
//! Exit codes: 0 every expectation held, 1 one did not, 2 bad input (a
//! scenario file, a duplicate scenario name, an argument) before anything
//! flies, 130 interrupted (the results written so far are kept).

use crate::air_config::AirConfigKeys;
use crate::commands::{EXIT_BAD_INPUT, EXIT_REFUSED};
use crate::flight::{self, FlightSetup, VehicleLink};
use crate::procs::{air_bin_checked, create_out_dir, exit_code_for, sibling};
use crate::report;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rrtqx_common::scenario::Scenario;
use serde_json::Value;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};

pub const EXIT_INTERRUPTED: i32 = 130;

#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Scenario files (TOML), flown in this order.
    #[arg(required = true, value_name = "SCENARIO")]
    pub scenarios: Vec<PathBuf>,
    /// Fly each scenario with seeds 1..=K (the sim's disturbances).
    #[arg(long, value_name = "K", default_value_t = 1,
          value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub seeds: u64,
    /// Runs at a time.
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u64).range(1..=64))]
    pub jobs: u64,
    /// Results go to DIR/<name>-s<seed>/.
    #[arg(long, value_name = "DIR", default_value = "runs")]
    pub out: PathBuf,
    /// Print only the JSON array of every result.json on stdout.
    #[arg(long)]
    pub json: bool,
    /// Fly only shard I of N: the runs, ordered by scenario as given then
    /// by seed, go round-robin, run j (from 0) to shard (j mod N) + 1.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    /// Air parameter file passed to every rrtqx-air. Its
    /// `control.learning.learned_file` (learned tracker weights) is read and
    /// written by a single run, so runs in a row chain the weights; with
    /// several runs each flies from its own copy, `<run dir>/learned.json`.
    #[arg(long, value_name = "FILE")]
    pub air_config: Option<PathBuf>,
    /// The link between air and the simulated vehicle.
    #[arg(long, value_enum, default_value = "zenoh")]
    pub link: VehicleLink,
    #[command(flatten)]
    pub view: crate::record::live::ViewArgs,
    #[command(flatten)]
    pub pin: crate::cpu_slot::PinArgs,
}

/// `I/N` with 1 ≤ I ≤ N.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("'{s}' is not I/N"))?;
        let index: u64 = i.trim().parse().map_err(|_| format!("'{i}' is not a number"))?;
        let count: u64 = n.trim().parse().map_err(|_| format!("'{n}' is not a number"))?;
        if count == 0 || index == 0 || index > count {
            return Err(format!("shard {index}/{count}: I must be in 1..=N"));
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    /// Does run `j` (from 0, in plan order) belong to this shard?
    pub fn takes(&self, j: usize) -> bool {
        (j as u64 % self.count) + 1 == self.index
    }
}

/// One planned run.
#[derive(Clone, Debug)]
struct Job {
    order: usize,
    scenario: Arc<Scenario>,
    path: PathBuf,
    seed: u64,
}

/// Every scenario × seed, in order, this shard's only.
fn plan(scenarios: &[(PathBuf, Arc<Scenario>)], seeds: u64, shard: Option<Shard>) -> Vec<Job> {
    let all = scenarios
        .iter()
        .flat_map(|(path, s)| (1..=seeds).map(move |seed| (path.clone(), s.clone(), seed)));
    all.enumerate()
        .filter(|(j, _)| shard.is_none_or(|s| s.takes(*j)))
        .enumerate()
        .map(|(order, (_, (path, scenario, seed)))| Job { order, scenario, path, seed })
        .collect()
}

/// Load every scenario or say which one is wrong and why.
fn load(paths: &[PathBuf]) -> Result<Vec<(PathBuf, Arc<Scenario>)>, String> {
    let mut out: Vec<(PathBuf, Arc<Scenario>)> = Vec::new();
    for path in paths {
        let s = Scenario::load(path).map_err(|e| e.to_string())?;
        if let Some((other, _)) = out.iter().find(|(_, o)| o.name() == s.name()) {
            return Err(format!(
                "{}: name: '{}' is also the name of {} (result folders are named by it)",
                path.display(),
                s.name(),
                other.display()
            ));
        }
        out.push((path.clone(), Arc::new(s)));
    }
    Ok(out)
}

pub fn run(args: &RunArgs) -> i32 {
    let scenarios = match load(&args.scenarios) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("rrtqx-ground run: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let learned = match AirConfigKeys::read(args.air_config.as_deref()) {
        Ok(keys) => keys.learned_file,
        Err(e) => {
            let c = args.air_config.as_deref().unwrap_or(Path::new("")).display();
            eprintln!("rrtqx-ground run: --air-config {c}: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    match fly_all(args, &scenarios, learned.as_deref()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("rrtqx-ground run: {e:#}");
            exit_code_for(&e)
        }
    }
}

/// Give a run of several its own copy of the learned weights in its folder
/// (none when the configured file does not exist yet: air creates it).
fn learned_copy(source: &Path, run_dir: &Path) -> anyhow::Result<PathBuf> {
    let copy = run_dir.join("learned.json");
    std::fs::create_dir_all(run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    if source.exists() {
        std::fs::copy(source, &copy)
            .with_context(|| format!("copying {} to {}", source.display(), copy.display()))?;
    } else if copy.exists() {
        std::fs::remove_file(&copy).with_context(|| format!("removing {}", copy.display()))?;
    }
    Ok(copy)
}

fn fly_all(
    args: &RunArgs,
    scenarios: &[(PathBuf, Arc<Scenario>)],
    learned: Option<&Path>,
) -> anyhow::Result<i32> {
    let jobs = plan(scenarios, args.seeds, args.shard);
    let (sim_bin, air_bin) = (sibling("rrtqx-sim")?, air_bin_checked(args.air_config.as_deref())?);
    // A single run uses the configured file itself (air resolves it).
    let copied_from = learned.filter(|_| jobs.len() > 1).map(Path::to_path_buf);
    create_out_dir(&args.out)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;

    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} runs  {elapsed_precise}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let total = jobs.len();
    let queue = Arc::new(Mutex::new(VecDeque::from(jobs)));
    let (done_tx, done_rx) = mpsc::channel::<(usize, Value)>();
    let workers: Vec<_> = (0..args.jobs.min(total.max(1) as u64))
        .map(|_| {
            let (queue, done_tx, stop) = (queue.clone(), done_tx.clone(), stop.clone());
            let (sim_bin, air_bin, args) = (sim_bin.clone(), air_bin.clone(), args.clone());
            let copied_from = copied_from.clone();
            std::thread::spawn(move || loop {
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                let Some(job) = queue.lock().unwrap_or_else(|p| p.into_inner()).pop_front() else {
                    break;
                };
                let result =
                    fly_one(&job, &args, &sim_bin, &air_bin, copied_from.as_deref(), &stop);
                if done_tx.send((job.order, result)).is_err() {
                    break;
                }
            })
        })
        .collect();
    drop(done_tx);
    let mut results: Vec<(usize, Value)> = Vec::with_capacity(total);
    for (order, result) in done_rx {
        bar.set_message(format!(
            "{}-s{} {}",
            result["scenario"].as_str().unwrap_or("?"),
            result["seed"],
            if result["pass"] == true { "pass" } else { "FAIL" }
        ));
        bar.inc(1);
        results.push((order, result));
    }
    for w in workers {
        let _ = w.join();
    }
    bar.finish_and_clear();
    results.sort_by_key(|(order, _)| *order);
    let results: Vec<Value> = results.into_iter().map(|(_, r)| r).collect();
    if args.json {
        println!("{}", Value::Array(results.clone()));
    } else {
        print!("{}", report::markdown(&results));
    }
    let interrupted = stop.load(Ordering::SeqCst);
    if interrupted {
        eprintln!(
            "rrtqx-ground run: interrupted after {} of {total} runs; results in {}",
            results.len(),
            args.out.display()
        );
        return Ok(EXIT_INTERRUPTED);
    }
    let failed = results.iter().filter(|r| r["pass"] != true).count();
    if !args.json {
        println!("{} of {} runs passed; results in {}", total - failed, total, args.out.display());
    }
    Ok(if failed == 0 { 0 } else { EXIT_REFUSED })
}

/// Fly one job and write its result.json; a harness failure is an `error`
/// outcome with its reason.
fn fly_one(
    job: &Job,
    args: &RunArgs,
    sim_bin: &Path,
    air_bin: &Path,
    learned_from: Option<&Path>,
    stop: &AtomicBool,
) -> Value {
    let dir = flight::run_dir(&args.out, &job.scenario, job.seed);
    let result = match learned_from.map(|source| learned_copy(source, &dir)).transpose() {
        Ok(learned) => fly_in(job, args, sim_bin, air_bin, learned, &dir, stop),
        Err(e) => error_result(job, &format!("{e:#}"), stop),
    };
    let text = format!("{result:#}\n");
    if let Err(e) =
        std::fs::create_dir_all(&dir).and_then(|_| write_atomic(&dir.join("result.json"), &text))
    {
        eprintln!("rrtqx-ground run: writing {}: {e}", dir.display());
    }
    result
}

/// Fly one job in `dir`; a harness failure is an `error` outcome.
fn fly_in(
    job: &Job,
    args: &RunArgs,
    sim_bin: &Path,
    air_bin: &Path,
    learned: Option<PathBuf>,
    dir: &Path,
    stop: &AtomicBool,
) -> Value {
    let setup = FlightSetup {
        learned,
        scenario_path: job.path.clone(),
        seed: job.seed,
        air_config: args.air_config.clone(),
        link: args.link,
        lockstep: true,
        pin: !args.pin.no_pin,
        sim_bin: sim_bin.to_path_buf(),
        air_bin: air_bin.to_path_buf(),
        work_dir: dir.to_path_buf(),
        viewer: args.view.viewer(),
    };
    match flight::fly(&job.scenario, &setup, stop) {
        Ok(f) => {
            let events = dir.join("events.txt");
            if let Err(e) = std::fs::write(&events, flight::events_text(&f)) {
                eprintln!("rrtqx-ground run: writing {}: {e}", events.display());
            }
            flight::result_json(&job.scenario, job.seed, &f)
        }
        Err(e) => error_result(job, &format!("{e:#}"), stop),
    }
}

fn error_result(job: &Job, error: &str, stop: &AtomicBool) -> Value {
    let outcome = if stop.load(Ordering::SeqCst) { "aborted" } else { "error" };
    flight::unflown_result_json(&job.scenario, job.seed, outcome, error)
}

fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_plan_round_robin() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "1/0", "x/2", "3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
        let lab = Arc::new(Scenario::load(&path).unwrap());
        let scenarios = vec![(path.clone(), lab.clone())];
        let all = plan(&scenarios, 7, None);
        assert_eq!(all.iter().map(|j| j.seed).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6, 7]);
        let mut seen = Vec::new();
        for i in 1..=3 {
            let shard = Shard { index: i, count: 3 };
            seen.extend(plan(&scenarios, 7, Some(shard)).into_iter().map(|j| j.seed));
        }
        seen.sort();
        assert_eq!(seen, vec![1, 2, 3, 4, 5, 6, 7], "every run in exactly one shard");
        let first: Vec<u64> = plan(&scenarios, 7, Some(Shard { index: 1, count: 3 }))
            .iter()
            .map(|j| j.seed)
            .collect();
        assert_eq!(first, vec![1, 4, 7]);
    }
}
