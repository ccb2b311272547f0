//! One evaluator for the whole server, off the async threads, with coalescing (the dynamic
//! batcher of an inference server): a bounded queue in front of one worker thread that owns
//! the [`Evaluator`] (the GPU context, or the CPU). When the worker frees up it takes every job
//! queued — up to `max_batch` problems — and answers them with **one** backend call
//! ([`Evaluator::solve_batch`]: one GPU submission, or the CPU's pool of one thread per core);
//! each caller gets its own answers back, in the order it sent them. By default the worker adds
//! no delay (`batch_window` = 0): what arrived while the previous call ran is the next batch. A
//! window waits that long after the first job for more, trading latency for larger batches.
//!
//! A full queue refuses at once (503 with `Retry-After`), so latency stays bounded past
//! capacity. A panic inside a backend call is caught: the callers of that batch get a 500, the
//! worker goes on.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;
use tracing::{debug, error};

use super::error::ApiError;
use super::metrics::{BackendLabel, Metrics};
use crate::guidance::backend::{Backend, EvalJob, Evaluator, Used};
use crate::guidance::{Guidance, OwnedProblem, Solution};

/// One problem to evaluate.
#[derive(Debug)]
pub struct EvalItem {
    /// The guidance (shared tables, its own scratch).
    pub guidance: Guidance,
    /// The tick's problem.
    pub problem: OwnedProblem,
    /// Whether every pair must be evaluated (diagnostics).
    pub exhaustive: bool,
}

/// One problem's answer.
#[derive(Debug)]
pub struct EvalResult {
    /// The solution.
    pub solution: Solution,
    /// Who answered.
    pub used: Used,
    /// The item, back: its guidance for the next tick (its scratch space stays allocated), its
    /// problem for a session that records them.
    pub item: EvalItem,
}

/// Evaluates `items` with `evaluator` in one backend call ([`Evaluator::solve_batch`]: one GPU
/// submission, or the CPU's pool); the answers in `items` order. What the dispatcher's worker
/// runs for each batch, and what callers with an evaluator of their own run directly (the
/// in-process client, the lockstep Monte Carlo).
pub fn evaluate(evaluator: &mut Evaluator, mut items: Vec<EvalItem>) -> Vec<EvalResult> {
    let (solutions, used) = {
        let mut jobs: Vec<EvalJob> = items
            .iter_mut()
            .map(|it| EvalJob {
                guidance: &mut it.guidance,
                problem: it.problem.problem(),
                exhaustive: it.exhaustive,
            })
            .collect();
        evaluator.solve_batch(&mut jobs)
    };
    assert_eq!(solutions.len(), items.len(), "one solution per problem");
    items
        .into_iter()
        .zip(solutions)
        .map(|(item, solution)| EvalResult {
            solution,
            used: used.clone(),
            item,
        })
        .collect()
}

type Reply = oneshot::Sender<Result<Vec<EvalResult>, ()>>;

struct Job {
    items: Vec<EvalItem>,
    /// Items the job sent (its answers, in order).
    n: usize,
    reply: Reply,
}

/// How the worker batches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DispatchConfig {
    /// Jobs the queue holds; one more is refused with 503.
    pub queue_capacity: usize,
    /// Most problems in one backend call.
    pub max_batch: usize,
    /// Time to wait for more jobs after the first (0: none).
    pub batch_window: Duration,
}

impl Default for DispatchConfig {
    fn default() -> Self {
        Self {
            queue_capacity: 256,
            max_batch: 64,
            batch_window: Duration::ZERO,
        }
    }
}

/// The evaluator's front: a bounded queue to its worker thread.
#[derive(Debug)]
pub struct Dispatcher {
    tx: Mutex<Option<SyncSender<Job>>>,
    depth: Arc<AtomicUsize>,
    config: DispatchConfig,
    backend: Backend,
    adapter: Option<String>,
    crossover: Option<crate::compute::Crossover>,
    metrics: Arc<Metrics>,
    worker: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl Dispatcher {
    /// Starts the worker thread that owns `evaluator`.
    #[must_use]
    pub fn start(evaluator: Evaluator, config: DispatchConfig, metrics: Arc<Metrics>) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel(config.queue_capacity.max(1));
        let depth = Arc::new(AtomicUsize::new(0));
        let backend = evaluator.backend();
        let adapter = evaluator.adapter().map(str::to_owned);
        let crossover = evaluator.crossover().cloned();
        let worker = {
            let depth = Arc::clone(&depth);
            let metrics = Arc::clone(&metrics);
            std::thread::Builder::new()
                .name("ccoguide-evaluator".into())
                .spawn(move || work(evaluator, &rx, &depth, config, &metrics))
                .expect("the evaluator thread starts")
        };
        Self {
            tx: Mutex::new(Some(tx)),
            depth,
            config,
            backend,
            adapter,
            crossover,
            metrics,
            worker: Mutex::new(Some(worker)),
        }
    }

    /// The evaluator the worker opened (`gpu` when a GPU is in use).
    #[must_use]
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The GPU adapter, when one is open.
    #[must_use]
    pub fn adapter(&self) -> Option<&str> {
        self.adapter.as_deref()
    }

    /// `auto`'s measured GPU/CPU crossover, when `auto` opened a GPU.
    #[must_use]
    pub fn crossover(&self) -> Option<&crate::compute::Crossover> {
        self.crossover.as_ref()
    }

    /// The batching configuration.
    #[must_use]
    pub fn config(&self) -> DispatchConfig {
        self.config
    }

    /// Jobs waiting now.
    #[must_use]
    pub fn depth(&self) -> usize {
        self.depth.load(Ordering::Relaxed)
    }

    /// Refuses at once when the queue is full (before a request is even parsed: past capacity
    /// a refusal costs no parsing, no validation and no sample drawing); the send itself is
    /// still checked in [`Self::evaluate`].
    pub fn admit(&self) -> Result<(), ApiError> {
        if self.depth() >= self.config.queue_capacity.max(1) {
            self.metrics.reject("queue_full");
            return Err(self.full());
        }
        Ok(())
    }

    fn full(&self) -> ApiError {
        ApiError::overloaded(
            format!(
                "the evaluator's queue is full ({} jobs waiting)",
                self.config.queue_capacity
            ),
            1,
        )
    }

    /// Evaluates `items` (answers in their order); 503 at once when the queue is full.
    pub async fn evaluate(&self, items: Vec<EvalItem>) -> Result<Vec<EvalResult>, ApiError> {
        let (reply, rx) = oneshot::channel();
        let job = Job {
            n: items.len(),
            items,
            reply,
        };
        // Counted before the send: the worker may take the job before this thread goes on.
        let d = self.depth.fetch_add(1, Ordering::Relaxed) + 1;
        let sent = {
            let tx = self.tx.lock().expect("dispatcher lock");
            match tx.as_ref() {
                Some(tx) => tx.try_send(job),
                None => Err(TrySendError::Disconnected(job)),
            }
        };
        if sent.is_err() {
            self.depth.fetch_sub(1, Ordering::Relaxed);
        }
        match sent {
            Ok(()) => {
                self.metrics.queue_depth.set(d as i64);
            }
            Err(TrySendError::Full(_)) => {
                self.metrics.reject("queue_full");
                return Err(self.full());
            }
            Err(TrySendError::Disconnected(_)) => {
                error!("the evaluator thread is gone");
                return Err(ApiError::internal());
            }
        }
        match rx.await {
            Ok(Ok(results)) => Ok(results),
            Ok(Err(())) | Err(_) => Err(ApiError::internal()),
        }
    }

    /// Stops the worker after the jobs already queued (the server's shutdown).
    pub fn shutdown(&self) {
        self.tx.lock().expect("dispatcher lock").take();
        if let Some(w) = self.worker.lock().expect("dispatcher lock").take() {
            let _ = w.join();
        }
    }
}

impl Drop for Dispatcher {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The worker: take a batch, answer it with one backend call, repeat until the queue closes.
fn work(
    mut evaluator: Evaluator,
    rx: &Receiver<Job>,
    depth: &AtomicUsize,
    config: DispatchConfig,
    metrics: &Metrics,
) {
    let mut fallbacks_seen = evaluator.gpu_fallbacks();
    while let Ok(first) = rx.recv() {
        let mut jobs = vec![first];
        let mut n: usize = jobs[0].items.len();
        let deadline = Instant::now() + config.batch_window;
        while n < config.max_batch {
            let next = if config.batch_window.is_zero() {
                rx.try_recv().map_err(|e| matches!(e, TryRecvError::Empty))
            } else {
                let left = deadline.saturating_duration_since(Instant::now());
                rx.recv_timeout(left)
                    .map_err(|e| matches!(e, RecvTimeoutError::Timeout))
            };
            match next {
                Ok(job) => {
                    n += job.items.len();
                    jobs.push(job);
                }
                Err(_) => break,
            }
        }
        let d = depth.fetch_sub(jobs.len(), Ordering::Relaxed) - jobs.len();
        metrics.queue_depth.set(d as i64);
        // A caller that went away (timeout, closed connection) needs no answer.
        jobs.retain(|j| !j.reply.is_closed());
        let n: usize = jobs.iter().map(|j| j.items.len()).sum();
        if n == 0 {
            continue;
        }
        metrics.batch_size.observe(n as f64);
        let items: Vec<EvalItem> = jobs.iter_mut().flat_map(|j| j.items.drain(..)).collect();
        let answered =
            std::panic::catch_unwind(AssertUnwindSafe(|| evaluate(&mut evaluator, items)));
        let fallbacks = evaluator.gpu_fallbacks();
        metrics.gpu_fallbacks.inc_by(fallbacks - fallbacks_seen);
        fallbacks_seen = fallbacks;
        match answered {
            Ok(results) => {
                let backend = results
                    .first()
                    .map_or(evaluator.backend(), |r| r.used.backend);
                metrics
                    .backend_calls
                    .get_or_create(&BackendLabel {
                        backend: backend.name().to_owned(),
                    })
                    .inc();
                for r in &results {
                    metrics.count_answer(&r.solution);
                }
                debug!(
                    problems = n,
                    jobs = jobs.len(),
                    backend = backend.name(),
                    "batch"
                );
                let mut it = results.into_iter();
                for job in jobs {
                    let results: Vec<EvalResult> = it.by_ref().take(job.n).collect();
                    // A caller that went away (timeout, closed connection) is no error.
                    let _ = job.reply.send(Ok(results));
                }
            }
            Err(panic) => {
                let why = super::error::panic_message(panic.as_ref());
                error!(problems = n, "a backend call panicked: {why}");
                metrics.reject("internal");
                for job in jobs {
                    let _ = job.reply.send(Err(()));
                }
            }
        }
    }
}
