//! Monte Carlo over several scenarios (`montecarlo --suite`, `--scenarios a,b`), shards for
//! batch schedulers (`--shard K/N`, or `--shards N` with the index from `JOB_COMPLETION_INDEX`
//! or `SLURM_ARRAY_TASK_ID`) and their merge (`montecarlo merge DIR… --out DIR`).
//!
//! A shard K/N flies the runs i with i mod N = K of every scenario and mode, and writes what an
//! unsharded run writes for those runs, with `shard` in `table.json`. The merge reads each
//! shard's `table.json` and `runs.csv` (whose numbers read back exactly: the CSV writer prints
//! the shortest representation of each f64), refuses shards that differ in anything but their
//! index — scenarios (name and digest of the file), seed, runs, modes, sample sets, sample
//! seed, parameters, code version — naming the field, checks that every shard 0 … N − 1 is
//! there once, and writes what the unsharded run writes. Timing fields aside (`wall_s`: the
//! slowest shard's; tick times) the outputs are equal, figures included.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::montecarlo::{
    ModeStats, MonteCarlo, MonteCarloConfig, Progress, ROW_COLUMNS, ROW_HEADER, RunRecord, Table,
    answered_by, fly, row_cells, samples_label, seeds_label, table_of, write, write_tables,
};
use super::scenario_file::ScenarioSpec;
use crate::error::{ParamError, SimError};
use crate::service::wire::ResolvedSamplesDto;

/// FNV-1a, 64 bits, of `bytes`.
#[must_use]
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The digest of a scenario file: FNV-1a 64 of its canonical compact JSON, in hex.
#[must_use]
pub fn digest(spec: &ScenarioSpec) -> String {
    let json = serde_json::to_string(spec).expect("a scenario serializes");
    format!("{:016x}", fnv1a64(json.as_bytes()))
}

/// The program that flies the runs: the package version and FNV-1a 64 of the executable
/// (shards of one binary agree; any other build, even of the same source, is another
/// version). Computed once per process.
#[must_use]
pub fn code_version() -> String {
    static VERSION: OnceLock<String> = OnceLock::new();
    VERSION
        .get_or_init(|| {
            let exe = std::env::current_exe().and_then(std::fs::read).map_or_else(
                |_| "unknown".to_owned(),
                |b| format!("{:016x}", fnv1a64(&b)),
            );
            format!("{}+{exe}", env!("CARGO_PKG_VERSION"))
        })
        .clone()
}

/// A JSON object whose keys keep the order they were inserted (and read) in.
#[derive(Clone, Debug, PartialEq)]
pub struct OrderedMap<V>(Vec<(String, V)>);

impl<V> Default for OrderedMap<V> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<V> OrderedMap<V> {
    /// Adds `key` (or replaces its value) at the end.
    pub fn insert(&mut self, key: &str, value: V) {
        self.0.retain(|(k, _)| k != key);
        self.0.push((key.to_owned(), value));
    }

    /// The value of `key`.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<&V> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    /// (key, value) in order.
    pub fn iter(&self) -> impl Iterator<Item = (&String, &V)> {
        self.0.iter().map(|(k, v)| (k, v))
    }

    /// Keys in order.
    pub fn keys(&self) -> impl Iterator<Item = &String> {
        self.0.iter().map(|(k, _)| k)
    }

    /// Entries.
    #[must_use]
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl<V> std::ops::Index<&str> for OrderedMap<V> {
    type Output = V;
    fn index(&self, key: &str) -> &V {
        self.get(key)
            .unwrap_or_else(|| panic!("no entry {key:?} in the table"))
    }
}

impl<V: Serialize> Serialize for OrderedMap<V> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (k, v)))
    }
}

impl<'de, V: Deserialize<'de>> Deserialize<'de> for OrderedMap<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct M<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for M<V> {
            type Value = OrderedMap<V>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, V>()? {
                    out.push((k, v));
                }
                Ok(OrderedMap(out))
            }
        }
        d.deserialize_map(M(std::marker::PhantomData))
    }
}

/// Shard K of N: the runs i with i mod N = K.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, in 0 … N − 1.
    pub index: usize,
    /// N ≥ 1.
    pub count: usize,
}

/// The environment variables a shard index is read from, in order: a Kubernetes Indexed Job's
/// and a Slurm job array's.
pub const SHARD_INDEX_VARS: [&str; 2] = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"];

impl Shard {
    /// Whether run `i` is this shard's.
    #[must_use]
    pub fn holds(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// Checks K < N, N in [1, 100 000].
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check_range("shard count", self.count as f64, 1.0, 1e5)?;
        if self.index >= self.count {
            return Err(ParamError::OutOfRange {
                name: "shard index".into(),
                value: self.index as f64,
                allowed: format!(
                    "0 … {} (below the shard count {})",
                    self.count - 1,
                    self.count
                ),
            });
        }
        Ok(())
    }

    /// Shard K of `count`, K read by `lookup` from the first of [`SHARD_INDEX_VARS`] that is
    /// set (pass `|k| std::env::var(k).ok()`).
    pub fn from_env(
        count: usize,
        lookup: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, ParamError> {
        for var in SHARD_INDEX_VARS {
            if let Some(v) = lookup(var) {
                let index = v.trim().parse::<usize>().map_err(|_| {
                    ParamError::invalid(var, format!("{v:?} is not a shard index (0, 1, …)"))
                })?;
                let s = Self { index, count };
                return s.validate().map(|()| s).map_err(|_| {
                    ParamError::invalid(
                        var,
                        format!(
                            "{index} is not below --shards {count} (number the tasks 0 … {}; Slurm: --array=0-{})",
                            count.saturating_sub(1),
                            count.saturating_sub(1)
                        ),
                    )
                });
            }
        }
        Err(ParamError::invalid(
            "--shards",
            format!(
                "needs the shard index in {} or {} (or give --shard K/N)",
                SHARD_INDEX_VARS[0], SHARD_INDEX_VARS[1]
            ),
        ))
    }

    /// The folder of this shard's outputs under `dir`: `dir/shard-K-of-N`.
    #[must_use]
    pub fn dir(&self, dir: &Path) -> PathBuf {
        dir.join(format!("shard-{}-of-{}", self.index, self.count))
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// `K/N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected K/N, e.g. 0/4"))?;
        let parse = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("{s:?}: expected K/N with whole numbers"))
        };
        let shard = Self {
            index: parse(k)?,
            count: parse(n)?,
        };
        shard.validate().map_err(|e| e.to_string())?;
        Ok(shard)
    }
}

/// `table.json` of a suite: what every scenario shares, and per scenario what a one-scenario
/// `table.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteTable {
    /// Runs per scenario and mode.
    pub runs: usize,
    /// Master seed S.
    pub seed: u64,
    /// Sample sets.
    pub samples: ResolvedSamplesDto,
    /// The sample seed of every run when fixed; null: run i's is derived from S + i.
    pub sample_seed: Option<u64>,
    /// Who answered the ticks over the suite.
    pub backend: String,
    /// Wall-clock time of the suite \[s\].
    pub wall_s: f64,
    /// The program that flew the runs.
    pub code_version: String,
    /// Which runs (absent: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The modes in the order given.
    pub mode_order: Vec<String>,
    /// The scenarios in the order given.
    pub scenario_order: Vec<String>,
    /// Per scenario, in that order.
    pub scenarios: OrderedMap<Table>,
}

/// What a suite returns.
#[derive(Clone, Debug)]
pub struct Suite {
    /// The table.
    pub table: SuiteTable,
    /// Every run: scenarios in order, then modes, seeds ascending.
    pub runs: Vec<RunRecord>,
}

/// Checks that `cfgs` make one suite: at least one, scenario names unique, and everything but
/// the scenario and its parameters the same.
fn check_suite(cfgs: &[MonteCarloConfig]) -> Result<(), SimError> {
    let Some(first) = cfgs.first() else {
        return Err(ParamError::invalid("scenarios", "needs at least one scenario").into());
    };
    for (i, c) in cfgs.iter().enumerate() {
        c.validate()?;
        if cfgs[..i].iter().any(|o| o.scenario.name == c.scenario.name) {
            return Err(ParamError::invalid(
                "scenarios",
                format!("lists {:?} twice", c.scenario.name),
            )
            .into());
        }
        let same = c.runs == first.runs
            && c.modes == first.modes
            && c.samples == first.samples
            && c.sample_seed == first.sample_seed
            && c.seed == first.seed
            && c.backend == first.backend
            && c.shard == first.shard;
        if !same {
            return Err(ParamError::invalid(
                "scenarios",
                "a suite's scenarios share runs, modes, samples, seeds, backend and shard",
            )
            .into());
        }
    }
    Ok(())
}

/// Runs every scenario of `cfgs` (one after the other, each in parallel as [`montecarlo`]
/// runs it); `progress` counts over the whole suite.
///
/// [`montecarlo`]: super::montecarlo::montecarlo
pub fn suite(cfgs: &[MonteCarloConfig], progress: Progress) -> Result<Suite, SimError> {
    check_suite(cfgs)?;
    let started = Instant::now();
    let per: Vec<usize> = cfgs
        .iter()
        .map(|c| c.run_indices().len() * c.modes.len())
        .collect();
    let total: usize = per.iter().sum();
    let collided = std::sync::atomic::AtomicUsize::new(0);
    let mut runs = Vec::with_capacity(total);
    let mut scenarios = OrderedMap::default();
    let mut before = 0;
    for (c, n) in cfgs.iter().zip(&per) {
        let t0 = Instant::now();
        let note = |hit: bool, done: usize| {
            let k = collided.fetch_add(usize::from(hit), std::sync::atomic::Ordering::Relaxed)
                + usize::from(hit);
            progress(before + done, total, k);
        };
        let mine = fly(c, &note)?;
        scenarios.insert(
            &c.scenario.name,
            table_of(c, &mine, t0.elapsed().as_secs_f64()),
        );
        runs.extend(mine);
        before += n;
    }
    let first = &cfgs[0];
    let table = SuiteTable {
        runs: first.runs,
        seed: first.seed,
        samples: scenarios[&first.scenario.name].samples.clone(),
        sample_seed: first.sample_seed,
        backend: answered_by(&runs),
        wall_s: started.elapsed().as_secs_f64(),
        code_version: code_version(),
        shard: first.shard,
        mode_order: first.modes.iter().map(|m| m.name().to_owned()).collect(),
        scenario_order: cfgs.iter().map(|c| c.scenario.name.clone()).collect(),
        scenarios,
    };
    Ok(Suite { table, runs })
}

/// The suite's `table.md`: one table, a row per scenario and mode.
#[must_use]
pub fn suite_markdown(t: &SuiteTable) -> String {
    let mut s = format!(
        "# Monte Carlo suite: {} runs per scenario and mode, {}, {}, backend {}\n\n",
        t.runs,
        seeds_label(t.runs, t.seed, t.shard),
        samples_label(&t.samples, t.sample_seed),
        t.backend,
    );
    s.push_str(&format!("| scenario | τ [s] | mode | {ROW_HEADER} |\n"));
    s.push_str(&format!("|{}\n", " --- |".repeat(ROW_COLUMNS + 3)));
    for (name, sc) in t.scenarios.iter() {
        for (mode, m) in sc.modes.iter() {
            s.push_str(&format!(
                "| `{name}` | {} | `{mode}` | {} |\n",
                sc.horizon_s,
                row_cells(m)
            ));
        }
    }
    s.push_str("\nRates are over the runs that did not fail (— when every run failed); intervals are 95 % Wilson intervals. CR avoidable · trapped splits CR by the hindsight class of each collided run's first contact; fallback ticks are the ticks that certified nothing (`max_time_to_collision`, eq. (77), or the hold). Each scenario's parameters are in table.json (`scenarios.<name>.params`).\n");
    s
}

/// Writes the suite's `table.json`, `table.md`, `runs.csv` and figures into `dir`.
pub fn write_suite(dir: &Path, suite: &Suite) -> Result<Vec<PathBuf>, SimError> {
    let mut files = write_tables(
        dir,
        &suite.table,
        &suite_markdown(&suite.table),
        &suite.runs,
    )?;
    files.extend(super::mc_plots::draw_suite(dir, suite)?);
    Ok(files)
}

/// What a merge gives: a one-scenario Monte Carlo or a suite.
#[derive(Clone, Debug)]
pub enum Merged {
    /// Shards of `montecarlo --scenario …`.
    One(MonteCarlo),
    /// Shards of `montecarlo --suite` or `--scenarios …`.
    Suite(Suite),
}

impl Merged {
    /// Writes what the unsharded run writes into `dir`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, SimError> {
        match self {
            Self::One(mc) => write(dir, mc),
            Self::Suite(s) => write_suite(dir, s),
        }
    }
}

/// A shard's outputs as read back.
struct ShardOut {
    dir: PathBuf,
    suite: Option<SuiteTable>,
    tables: Vec<Table>,
    runs: Vec<RunRecord>,
}

fn merge_err(reason: String) -> SimError {
    ParamError::invalid("merge", reason).into()
}

fn read_shard(dir: &Path) -> Result<ShardOut, SimError> {
    let io = |path: PathBuf| {
        move |source: std::io::Error| SimError::Io {
            path: path.display().to_string(),
            source,
        }
    };
    let path = dir.join("table.json");
    let text = std::fs::read_to_string(&path).map_err(io(path.clone()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| merge_err(format!("{}: {e}", path.display())))?;
    let bad = |e: serde_json::Error| merge_err(format!("{}: {e}", path.display()));
    // From the text, not the value: a JSON value sorts its keys, the tables keep their order.
    let (suite, tables) = if value.get("scenarios").is_some() {
        let t: SuiteTable = serde_json::from_str(&text).map_err(bad)?;
        let tables = t.scenarios.iter().map(|(_, v)| v.clone()).collect();
        (Some(t), tables)
    } else {
        (None, vec![serde_json::from_str(&text).map_err(bad)?])
    };
    let path = dir.join("runs.csv");
    let mut rd =
        csv::Reader::from_path(&path).map_err(|e| merge_err(format!("{}: {e}", path.display())))?;
    let runs = rd
        .deserialize::<RunRecord>()
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| merge_err(format!("{}: {e}", path.display())))?;
    Ok(ShardOut {
        dir: dir.to_owned(),
        suite,
        tables,
        runs,
    })
}

/// `field` of two shards, as JSON, must agree.
fn same<T: Serialize>(
    a: &ShardOut,
    b: &ShardOut,
    field: &str,
    x: &T,
    y: &T,
) -> Result<(), SimError> {
    let (x, y) = (
        serde_json::to_string(x).expect("serializes"),
        serde_json::to_string(y).expect("serializes"),
    );
    if x == y {
        Ok(())
    } else {
        Err(merge_err(format!(
            "{} and {} differ in {field}: {x} against {y}",
            a.dir.display(),
            b.dir.display()
        )))
    }
}

/// Merges the outputs of shards 0 … N − 1 (each directory written by one shard, in any order)
/// into what the unsharded run writes.
pub fn merge(dirs: &[PathBuf]) -> Result<Merged, SimError> {
    if dirs.is_empty() {
        return Err(merge_err("needs the directories of the shards".into()));
    }
    let shards: Vec<ShardOut> = dirs
        .iter()
        .map(|d| read_shard(d))
        .collect::<Result<_, _>>()?;
    let a = &shards[0];
    let shard_of = |s: &ShardOut| -> Result<Shard, SimError> {
        s.tables[0].shard.ok_or_else(|| {
            merge_err(format!(
                "{} holds every run, not a shard's (it has no `shard` in table.json)",
                s.dir.display()
            ))
        })
    };
    let count = shard_of(a)?.count;
    for b in &shards[1..] {
        same(
            a,
            b,
            "kind (suite or one scenario)",
            &a.suite.is_some(),
            &b.suite.is_some(),
        )?;
        let names = |s: &ShardOut| {
            s.tables
                .iter()
                .map(|t| t.scenario.clone())
                .collect::<Vec<_>>()
        };
        same(a, b, "scenarios", &names(a), &names(b))?;
        same(a, b, "shard count", &count, &shard_of(b)?.count)?;
        for (x, y) in a.tables.iter().zip(&b.tables) {
            let sc = &x.scenario;
            same(
                a,
                b,
                &format!("{sc}: scenario_digest"),
                &x.scenario_digest,
                &y.scenario_digest,
            )?;
            same(a, b, "seed", &x.seed, &y.seed)?;
            same(a, b, "runs", &x.runs, &y.runs)?;
            same(a, b, "mode_order", &x.mode_order, &y.mode_order)?;
            same(a, b, "samples", &x.samples, &y.samples)?;
            same(a, b, "sample_seed", &x.sample_seed, &y.sample_seed)?;
            same(a, b, &format!("{sc}: params"), &x.params, &y.params)?;
            same(a, b, &format!("{sc}: gains"), &x.gains, &y.gains)?;
            same(a, b, "code_version", &x.code_version, &y.code_version)?;
        }
    }
    let mut seen = vec![None; count];
    for s in &shards {
        let shard = shard_of(s)?;
        let k = shard.index;
        let seed = s.tables[0].seed;
        if let Some(r) = s.runs.iter().find(|r| {
            r.seed < seed || !shard.holds(usize::try_from(r.seed - seed).unwrap_or(usize::MAX))
        }) {
            return Err(merge_err(format!(
                "{} is shard {shard} but holds the run of seed {}",
                s.dir.display(),
                r.seed
            )));
        }
        if let Some(other) = seen[k].replace(&s.dir) {
            return Err(merge_err(format!(
                "{} and {} are both shard {k}/{count}",
                other.display(),
                s.dir.display()
            )));
        }
    }
    if let Some(k) = seen.iter().position(Option::is_none) {
        return Err(merge_err(format!("shard {k}/{count} is missing")));
    }
    // Every run in order: scenarios, modes, seeds.
    let t0 = &a.tables;
    let mut runs: Vec<RunRecord> = shards.iter().flat_map(|s| s.runs.clone()).collect();
    let key = |r: &RunRecord| -> Result<(usize, usize, u64), SimError> {
        let si = t0.iter().position(|t| t.scenario == r.scenario);
        let mi = si.and_then(|si| t0[si].mode_order.iter().position(|m| *m == r.mode));
        match (si, mi) {
            (Some(si), Some(mi)) => Ok((si, mi, r.seed)),
            _ => Err(merge_err(format!(
                "a run of scenario {:?}, mode {:?} belongs to no table",
                r.scenario, r.mode
            ))),
        }
    };
    let mut keyed = Vec::with_capacity(runs.len());
    for r in runs.drain(..) {
        keyed.push((key(&r)?, r));
    }
    keyed.sort_by_key(|(k, _)| *k);
    let runs: Vec<RunRecord> = keyed.into_iter().map(|(_, r)| r).collect();
    let wall = |i: usize| {
        shards
            .iter()
            .map(|s| s.tables[i].wall_s)
            .fold(0.0, f64::max)
    };
    let mut tables = Vec::with_capacity(t0.len());
    for (i, t) in t0.iter().enumerate() {
        let mine: Vec<RunRecord> = runs
            .iter()
            .filter(|r| r.scenario == t.scenario)
            .cloned()
            .collect();
        let mut modes = OrderedMap::default();
        for m in &t.mode_order {
            let of_mode: Vec<RunRecord> = mine.iter().filter(|r| r.mode == *m).cloned().collect();
            if of_mode.len() != t.runs {
                return Err(merge_err(format!(
                    "{}, mode {m}: {} runs in the shards, {} expected",
                    t.scenario,
                    of_mode.len(),
                    t.runs
                )));
            }
            modes.insert(m, ModeStats::of(&of_mode));
        }
        tables.push(Table {
            backend: answered_by(&mine),
            wall_s: wall(i),
            shard: None,
            modes,
            ..t.clone()
        });
    }
    Ok(match &a.suite {
        None => Merged::One(MonteCarlo {
            table: tables.pop().expect("one table"),
            runs,
        }),
        Some(st) => {
            let mut scenarios = OrderedMap::default();
            for t in tables {
                scenarios.insert(&t.scenario.clone(), t);
            }
            Merged::Suite(Suite {
                table: SuiteTable {
                    backend: answered_by(&runs),
                    wall_s: shards
                        .iter()
                        .filter_map(|s| s.suite.as_ref().map(|t| t.wall_s))
                        .fold(0.0, f64::max),
                    shard: None,
                    scenarios,
                    ..st.clone()
                },
                runs,
            })
        }
    })
}
