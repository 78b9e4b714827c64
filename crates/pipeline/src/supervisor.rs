//! The supervisor: runs a pipeline's components (child processes, or threads with
//! `--in-process`), restarts a crashed one with exponential backoff up to its restart limit
//! (restarts within a minute: a crash loop gives up, an occasional crash is always restarted),
//! logs every event (tracing, and the status file), and shuts down in order: applications
//! first, then the recorder, then the sources (bridge, replays, remote channels).
//!
//! A component that exits with success is finished, not restarted. The run ends when the stop
//! flag is set (SIGINT/SIGTERM) or when every source has finished (the bridge stops at the
//! pipeline's length); the remaining components are then asked to stop (SIGTERM, or their stop
//! flag), stage by stage, and killed if they do not within the grace period.
//!
//! The status file (`status.json`) is rewritten on every change: per component its state,
//! current pid, restarts and exits, plus the list of events. Tests and tools find pids there.

use std::ffi::OsString;
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::nodes::write_json_atomic;

/// The body of a thread component: runs until its stop flag is set, `Err` is a crash.
pub type ThreadBody = Arc<dyn Fn(Arc<AtomicBool>) -> Result<(), ComponentError> + Send + Sync>;

/// The readiness check of the sources (see [`SupervisorOptions::sources_ready`]).
pub type ReadyCheck = Arc<dyn Fn() -> Result<(), NotReady> + Send + Sync>;

/// Why a component could not start, or why it ended with a failure (its text is the
/// component's `last_exit` in the status file).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ComponentError {
    /// Its log file or stdout file could not be opened.
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Its process could not be spawned.
    #[error("{}: {source}", program.display())]
    Spawn {
        /// The program.
        program: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Its thread could not be spawned.
    #[error(transparent)]
    SpawnThread(std::io::Error),
    /// Its process exited unsuccessfully (`exit code 1`, `signal 9`).
    #[error("{}", describe_exit(*.0))]
    Exited(std::process::ExitStatus),
    /// Its process could not be waited for.
    #[error(transparent)]
    Wait(std::io::Error),
    /// Its thread panicked.
    #[error("panicked")]
    Panicked,
    /// Its thread body failed.
    #[error(transparent)]
    Failed(Box<dyn std::error::Error + Send + Sync + 'static>),
}

impl ComponentError {
    /// A thread body's failure `e`.
    pub fn failed(e: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> ComponentError {
        ComponentError::Failed(e.into())
    }
}

/// A source's buffer did not appear in time (the readiness check of a run).
#[derive(Debug, thiserror::Error)]
#[error("{topic}: {source}")]
pub struct NotReady {
    /// The buffer's topic.
    pub topic: String,
    /// Why it could not be opened.
    #[source]
    pub source: syncscan_shm::SegmentOpenError,
}

/// How a component runs.
#[derive(Clone)]
pub enum Launch {
    /// A child process: program and arguments.
    Process {
        /// The program.
        program: PathBuf,
        /// Its arguments.
        args: Vec<OsString>,
        /// Its stdout goes here (default: the log file).
        stdout: Option<PathBuf>,
    },
    /// A thread of the supervisor's process.
    Thread(ThreadBody),
}

impl std::fmt::Debug for Launch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Launch::Process { program, args, .. } => f
                .debug_struct("Process")
                .field("program", program)
                .field("args", args)
                .finish(),
            Launch::Thread(_) => f.write_str("Thread"),
        }
    }
}

/// When a component starts and stops.
#[derive(Copy, Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Sources: started first, stopped last; the run ends when all have finished.
    Source,
    /// The recorder: started after the sources' buffers exist, stopped after the apps.
    Recorder,
    /// Applications: started last, stopped first.
    App,
}

/// One component of a pipeline.
#[derive(Clone, Debug)]
pub struct ComponentSpec {
    /// Unique name (`bridge`, `record`, an app's name).
    pub name: String,
    /// How it runs.
    pub launch: Launch,
    /// Its stage.
    pub stage: Stage,
    /// Restarts allowed after crashes within [`RESTART_WINDOW`] (a crash loop gives up; a
    /// component that crashes now and then is restarted every time).
    pub max_restarts: u32,
    /// Where its stderr (and stdout, unless redirected) goes; appended across restarts.
    pub log: Option<PathBuf>,
}

/// What a component is doing.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Not started yet.
    Pending,
    /// Running.
    Running,
    /// Crashed; restarts at the backoff deadline.
    Backoff,
    /// Exited with success.
    Finished,
    /// Crashed and out of restarts (or failed to start).
    Failed,
    /// Stopped by the supervisor.
    Stopped,
}

/// One component in the status file.
#[derive(Clone, Debug, Serialize)]
pub struct ComponentStatus {
    /// Its name.
    pub name: String,
    /// Its stage.
    pub stage: Stage,
    /// Its state.
    pub state: State,
    /// The current (or last) pid; 0 for threads.
    pub pid: u32,
    /// Every pid it ran as, in order.
    pub pids: Vec<u32>,
    /// Restarts so far.
    pub restarts: u32,
    /// The last exit, as text (`exit code 1`, `signal 9`, `ok`).
    pub last_exit: Option<String>,
}

/// One event of the run.
#[derive(Clone, Debug, Serialize)]
pub struct Event {
    /// Seconds since the supervisor started.
    pub t: f64,
    /// The component.
    pub component: String,
    /// What happened (`started`, `exited`, `crashed`, `restarting`, `gave_up`, `stopping`,
    /// `killed`).
    pub event: String,
    /// Details.
    pub detail: String,
}

/// The status file's document.
#[derive(Clone, Debug, Serialize)]
pub struct Status {
    /// The supervisor's pid.
    pub pid: u32,
    /// The topic prefix of the run.
    pub prefix: String,
    /// Whether the run is over.
    pub done: bool,
    /// The components.
    pub components: Vec<ComponentStatus>,
    /// The events.
    pub events: Vec<Event>,
}

enum Running {
    Child(Child),
    Thread(JoinHandle<Result<(), ComponentError>>, Arc<AtomicBool>),
}

/// The window of the restart limit: a component that crashed more than its `max_restarts`
/// times within it is given up.
pub const RESTART_WINDOW: Duration = Duration::from_secs(60);

struct Slot {
    spec: ComponentSpec,
    status: ComponentStatus,
    running: Option<Running>,
    restart_at: Option<Instant>,
    /// When it crashed within the last [`RESTART_WINDOW`].
    crashes: std::collections::VecDeque<Instant>,
}

/// Options of a run.
#[derive(Clone)]
pub struct SupervisorOptions {
    /// The status file.
    pub status_file: Option<PathBuf>,
    /// The topic prefix (reported in the status file).
    pub prefix: String,
    /// First backoff after a crash (doubled per restart, at most 5 s).
    pub backoff: Duration,
    /// How long a component may take to stop before it is killed.
    pub grace: Duration,
    /// Called before the recorder and the apps start (e.g. waits for the sources' buffers).
    pub sources_ready: Option<ReadyCheck>,
}

impl std::fmt::Debug for SupervisorOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SupervisorOptions")
            .field("status_file", &self.status_file)
            .field("prefix", &self.prefix)
            .field("backoff", &self.backoff)
            .field("grace", &self.grace)
            .finish_non_exhaustive()
    }
}

/// Why the supervisor failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SuperviseError {
    /// A component could not be started at all.
    #[error("component {name}: cannot start: {source}")]
    Start {
        /// The component.
        name: String,
        /// Why.
        #[source]
        source: ComponentError,
    },
    /// The sources were not ready.
    #[error("sources not ready: {0}")]
    NotReady(#[from] NotReady),
    /// The status file could not be written.
    #[error("status file: {0}")]
    Status(#[source] crate::nodes::NodeError),
}

/// The result of a run.
#[derive(Clone, Debug, Serialize)]
pub struct RunOutcome {
    /// Whether it was stopped by the stop flag (signal) rather than by its sources finishing.
    pub interrupted: bool,
    /// The final status.
    pub status: Status,
}

/// The supervisor of one run; see the [module docs](self).
pub struct Supervisor {
    slots: Vec<Slot>,
    opts: SupervisorOptions,
    events: Vec<Event>,
    t0: Instant,
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor")
            .field("components", &self.slots.len())
            .finish()
    }
}

fn describe_exit(st: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (st.code(), st.signal()) {
        (Some(0), _) => "ok".into(),
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

impl Supervisor {
    /// A supervisor of `components` (names must be unique).
    pub fn new(components: Vec<ComponentSpec>, opts: SupervisorOptions) -> Supervisor {
        let slots = components
            .into_iter()
            .map(|spec| Slot {
                status: ComponentStatus {
                    name: spec.name.clone(),
                    stage: spec.stage,
                    state: State::Pending,
                    pid: 0,
                    pids: Vec::new(),
                    restarts: 0,
                    last_exit: None,
                },
                spec,
                running: None,
                restart_at: None,
                crashes: std::collections::VecDeque::new(),
            })
            .collect();
        Supervisor {
            slots,
            opts,
            events: Vec::new(),
            t0: Instant::now(),
        }
    }

    fn event(&mut self, component: &str, event: &str, detail: String) {
        match event {
            "crashed" | "restarting" | "gave_up" | "killed" => tracing::warn!(component, detail, "{event}"),
            _ => tracing::info!(component, detail, "{event}"),
        }
        self.events.push(Event {
            t: self.t0.elapsed().as_secs_f64(),
            component: component.into(),
            event: event.into(),
            detail,
        });
    }

    /// The current status.
    pub fn status(&self, done: bool) -> Status {
        Status {
            pid: std::process::id(),
            prefix: self.opts.prefix.clone(),
            done,
            components: self.slots.iter().map(|s| s.status.clone()).collect(),
            events: self.events.clone(),
        }
    }

    fn write_status(&self, done: bool) -> Result<(), SuperviseError> {
        match &self.opts.status_file {
            Some(p) => write_json_atomic(p, &self.status(done)).map_err(SuperviseError::Status),
            None => Ok(()),
        }
    }

    fn start(&mut self, i: usize) -> Result<(), ComponentError> {
        let spec = self.slots[i].spec.clone();
        let running = match &spec.launch {
            Launch::Process { program, args, stdout } => {
                let mut cmd = Command::new(program);
                cmd.args(args).stdin(Stdio::null());
                // Own process group: a terminal's Ctrl-C reaches the supervisor only, which then
                // stops the components in order.
                cmd.process_group(0);
                // SAFETY: the closure runs in the child between fork and exec and only calls
                // prctl(2), which is async-signal-safe and touches no memory of the parent. It
                // makes the child get SIGTERM if the supervisor dies, so no component outlives it.
                unsafe {
                    cmd.pre_exec(|| {
                        if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                        Ok(())
                    });
                }
                let log = match &spec.log {
                    Some(p) => Some(open_append(p)?),
                    None => None,
                };
                match (stdout, &log) {
                    (Some(p), _) => {
                        cmd.stdout(File::create(p).map_err(|source| ComponentError::File {
                            path: p.clone(),
                            source,
                        })?);
                    }
                    (None, Some(f)) => {
                        cmd.stdout(f.try_clone().map_err(|source| ComponentError::File {
                            path: spec.log.clone().unwrap_or_default(),
                            source,
                        })?);
                    }
                    (None, None) => {
                        cmd.stdout(Stdio::null());
                    }
                }
                if let Some(f) = log {
                    cmd.stderr(f);
                }
                let child = cmd.spawn().map_err(|source| ComponentError::Spawn {
                    program: program.clone(),
                    source,
                })?;
                let pid = child.id();
                self.slots[i].status.pid = pid;
                self.slots[i].status.pids.push(pid);
                Running::Child(child)
            }
            Launch::Thread(body) => {
                let stop = Arc::new(AtomicBool::new(false));
                let (b, s) = (body.clone(), stop.clone());
                let h = std::thread::Builder::new()
                    .name(spec.name.clone())
                    .spawn(move || b(s))
                    .map_err(ComponentError::SpawnThread)?;
                self.slots[i].status.pids.push(0);
                Running::Thread(h, stop)
            }
        };
        self.slots[i].running = Some(running);
        self.slots[i].status.state = State::Running;
        let pid = self.slots[i].status.pid;
        self.event(&spec.name, "started", format!("pid {pid}"));
        Ok(())
    }

    /// Checks a running component; returns its exit (`Ok(())` success, `Err` a crash) if it
    /// has ended.
    fn poll(&mut self, i: usize) -> Option<Result<(), ComponentError>> {
        let done = match self.slots[i].running.as_mut()? {
            Running::Child(c) => match c.try_wait() {
                Ok(Some(st)) if st.success() => Some(Ok(())),
                Ok(Some(st)) => Some(Err(ComponentError::Exited(st))),
                Ok(None) => None,
                Err(e) => Some(Err(ComponentError::Wait(e))),
            },
            Running::Thread(h, _) => h.is_finished().then_some(Ok(())),
        };
        let done = done?;
        let r = match self.slots[i].running.take() {
            Some(Running::Thread(h, _)) => match h.join() {
                Ok(r) => r,
                Err(_) => Err(ComponentError::Panicked),
            },
            _ => done,
        };
        Some(r)
    }

    fn handle_exit(&mut self, i: usize, r: Result<(), ComponentError>, stopping: bool) {
        let name = self.slots[i].spec.name.clone();
        match r {
            Ok(()) => {
                self.slots[i].status.last_exit = Some("ok".into());
                self.slots[i].status.state = if stopping { State::Stopped } else { State::Finished };
                self.event(&name, "exited", "ok".into());
            }
            Err(e) => {
                let why = e.to_string();
                self.slots[i].status.last_exit = Some(why.clone());
                if stopping {
                    self.slots[i].status.state = State::Stopped;
                    self.event(&name, "exited", why);
                    return;
                }
                self.event(&name, "crashed", why);
                let s = &mut self.slots[i];
                let now = Instant::now();
                while s
                    .crashes
                    .front()
                    .is_some_and(|t| now.duration_since(*t) > RESTART_WINDOW)
                {
                    s.crashes.pop_front();
                }
                // Crashes before this one within the window.
                let n = s.crashes.len() as u32;
                s.crashes.push_back(now);
                if n < s.spec.max_restarts {
                    // The backoff grows with the crashes in the window, so a crash loop slows
                    // down while an occasional crash restarts at once.
                    let delay = (self.opts.backoff * 2u32.saturating_pow(n)).min(Duration::from_secs(5));
                    s.restart_at = Some(now + delay);
                    s.status.state = State::Backoff;
                    let left = s.spec.max_restarts - n;
                    self.event(
                        &name,
                        "restarting",
                        format!(
                            "in {} ms ({left} restarts left within {} s)",
                            delay.as_millis(),
                            RESTART_WINDOW.as_secs()
                        ),
                    );
                } else {
                    s.status.state = State::Failed;
                    let max = s.spec.max_restarts;
                    self.event(
                        &name,
                        "gave_up",
                        format!("after {max} restarts within {} s", RESTART_WINDOW.as_secs()),
                    );
                }
            }
        }
    }

    fn ask_to_stop(&mut self, i: usize) {
        let name = self.slots[i].spec.name.clone();
        match &self.slots[i].running {
            Some(Running::Child(c)) => {
                let pid = c.id() as libc::pid_t;
                // SAFETY: kill(2) with a pid we spawned and still own (not yet reaped by
                // try_wait/wait), so it cannot name a recycled process; it has no memory effects.
                unsafe {
                    libc::kill(pid, libc::SIGTERM);
                }
            }
            Some(Running::Thread(_, stop)) => stop.store(true, Ordering::Relaxed),
            None => return,
        }
        self.event(&name, "stopping", String::new());
    }

    fn kill(&mut self, i: usize) {
        let name = self.slots[i].spec.name.clone();
        if let Some(Running::Child(c)) = &mut self.slots[i].running {
            let _ = c.kill();
            let _ = c.wait();
            self.slots[i].running = None;
            self.slots[i].status.state = State::Stopped;
            self.slots[i].status.last_exit = Some("killed".into());
            self.event(&name, "killed", "did not stop within the grace period".into());
        }
    }

    /// Stops every running component of `stage`, waiting up to the grace period.
    fn stop_stage(&mut self, stage: Stage) -> Result<(), SuperviseError> {
        let idx: Vec<usize> = (0..self.slots.len())
            .filter(|&i| self.slots[i].spec.stage == stage)
            .collect();
        for &i in &idx {
            self.slots[i].restart_at = None;
            if self.slots[i].status.state == State::Backoff || self.slots[i].status.state == State::Pending {
                self.slots[i].status.state = State::Stopped;
            }
            self.ask_to_stop(i);
        }
        let deadline = Instant::now() + self.opts.grace;
        loop {
            let mut left = false;
            for &i in &idx {
                if let Some(r) = self.poll(i) {
                    self.handle_exit(i, r, true);
                }
                left |= self.slots[i].running.is_some();
            }
            if !left {
                break;
            }
            if Instant::now() >= deadline {
                for &i in &idx {
                    if self.slots[i].running.is_some() {
                        self.kill(i);
                    }
                }
                // Threads cannot be killed: wait for them.
                for &i in &idx {
                    if let Some(Running::Thread(h, _)) = self.slots[i].running.take() {
                        let r = h.join().unwrap_or_else(|_| Err(ComponentError::Panicked));
                        self.handle_exit(i, r, true);
                    }
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.write_status(false)
    }

    /// Runs until `stop` is set or every source has finished, then shuts down in order.
    /// `tick` is called about every 50 ms (progress bars).
    pub fn run(mut self, stop: &AtomicBool, mut tick: impl FnMut(&Status)) -> Result<RunOutcome, SuperviseError> {
        let order = [Stage::Source, Stage::Recorder, Stage::App];
        let mut interrupted = false;
        'start: for stage in order {
            for i in 0..self.slots.len() {
                if self.slots[i].spec.stage == stage {
                    if let Err(source) = self.start(i) {
                        let name = self.slots[i].spec.name.clone();
                        self.slots[i].status.state = State::Failed;
                        self.event(&name, "gave_up", format!("cannot start: {source}"));
                        for s in [Stage::App, Stage::Recorder, Stage::Source] {
                            self.stop_stage(s)?;
                        }
                        self.write_status(true)?;
                        return Err(SuperviseError::Start { name, source });
                    }
                }
            }
            self.write_status(false)?;
            if stage == Stage::Source {
                if let Some(ready) = self.opts.sources_ready.clone() {
                    if let Err(e) = ready() {
                        for s in [Stage::App, Stage::Recorder, Stage::Source] {
                            self.stop_stage(s)?;
                        }
                        self.write_status(true)?;
                        return Err(SuperviseError::NotReady(e));
                    }
                }
            }
            if stop.load(Ordering::Relaxed) {
                interrupted = true;
                break 'start;
            }
        }
        while !interrupted {
            if stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            let mut changed = false;
            for i in 0..self.slots.len() {
                if let Some(r) = self.poll(i) {
                    self.handle_exit(i, r, false);
                    changed = true;
                }
                if self.slots[i].status.state == State::Backoff
                    && self.slots[i].restart_at.is_some_and(|t| Instant::now() >= t)
                {
                    self.slots[i].restart_at = None;
                    self.slots[i].status.restarts += 1;
                    if let Err(detail) = self.start(i) {
                        let name = self.slots[i].spec.name.clone();
                        self.slots[i].status.state = State::Failed;
                        self.event(&name, "gave_up", format!("cannot restart: {detail}"));
                    }
                    changed = true;
                }
            }
            if changed {
                self.write_status(false)?;
            }
            let sources_active = self.slots.iter().any(|s| {
                s.spec.stage == Stage::Source
                    && matches!(s.status.state, State::Running | State::Backoff | State::Pending)
            });
            if !sources_active {
                break;
            }
            tick(&self.status(false));
            std::thread::sleep(Duration::from_millis(50));
        }
        for s in [Stage::App, Stage::Recorder, Stage::Source] {
            self.stop_stage(s)?;
        }
        self.write_status(true)?;
        Ok(RunOutcome {
            interrupted,
            status: self.status(true),
        })
    }
}

fn open_append(p: &Path) -> Result<File, ComponentError> {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(p)
        .map_err(|source| ComponentError::File {
            path: p.to_owned(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    fn opts() -> SupervisorOptions {
        SupervisorOptions {
            status_file: None,
            prefix: "test".into(),
            backoff: Duration::from_millis(10),
            grace: Duration::from_secs(2),
            sources_ready: None,
        }
    }

    #[test]
    fn a_crashing_process_is_restarted_until_its_limit() {
        let comps = vec![
            ComponentSpec {
                name: "src".into(),
                launch: Launch::Process {
                    program: "/bin/sh".into(),
                    args: vec!["-c".into(), "sleep 1".into()],
                    stdout: None,
                },
                stage: Stage::Source,
                max_restarts: 0,
                log: None,
            },
            ComponentSpec {
                name: "crasher".into(),
                launch: Launch::Process {
                    program: "/bin/sh".into(),
                    args: vec!["-c".into(), "exit 3".into()],
                    stdout: None,
                },
                stage: Stage::App,
                max_restarts: 2,
                log: None,
            },
        ];
        let stop = AtomicBool::new(false);
        let out = Supervisor::new(comps, opts()).run(&stop, |_| {}).unwrap();
        assert!(!out.interrupted);
        let c = &out.status.components[1];
        assert_eq!(c.restarts, 2, "{:?}", out.status.events);
        assert_eq!(c.state, State::Failed);
        assert_eq!(c.pids.len(), 3);
        assert_eq!(c.last_exit.as_deref(), Some("exit code 3"));
        assert_eq!(out.status.components[0].state, State::Finished);
        let restarts = out.status.events.iter().filter(|e| e.event == "restarting").count();
        assert_eq!(restarts, 2);
    }

    #[test]
    fn failing_threads_and_unstartable_programs_name_why() {
        let failing: ThreadBody = Arc::new(|_| Err(ComponentError::failed("no pose input")));
        let panicking: ThreadBody = Arc::new(|_| panic!("a node bug"));
        let thread = |name: &str, body: ThreadBody| ComponentSpec {
            name: name.into(),
            launch: Launch::Thread(body),
            stage: Stage::Source,
            max_restarts: 0,
            log: None,
        };
        let comps = vec![thread("failing", failing), thread("panicking", panicking)];
        let stop = AtomicBool::new(false);
        let out = Supervisor::new(comps, opts()).run(&stop, |_| {}).unwrap();
        let exits: Vec<Option<&str>> = out.status.components.iter().map(|c| c.last_exit.as_deref()).collect();
        assert_eq!(exits, [Some("no pose input"), Some("panicked")]);
        assert!(out.status.components.iter().all(|c| c.state == State::Failed));

        let missing = ComponentSpec {
            name: "missing".into(),
            launch: Launch::Process {
                program: "/nonexistent/syncscan".into(),
                args: Vec::new(),
                stdout: None,
            },
            stage: Stage::Source,
            max_restarts: 0,
            log: None,
        };
        let e = Supervisor::new(vec![missing], opts()).run(&stop, |_| {}).unwrap_err();
        match &e {
            SuperviseError::Start {
                name,
                source: ComponentError::Spawn { program, source },
            } => {
                assert_eq!(name, "missing");
                assert_eq!(program, Path::new("/nonexistent/syncscan"));
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
            }
            other => panic!("expected a spawn error, got {other:?}"),
        }
        assert!(
            e.to_string()
                .starts_with("component missing: cannot start: /nonexistent/syncscan: "),
            "{e}"
        );
    }

    #[test]
    fn stop_flag_stops_apps_before_sources() {
        let runs = Arc::new(AtomicU32::new(0));
        let r = runs.clone();
        let body: ThreadBody = Arc::new(move |stop: Arc<AtomicBool>| {
            r.fetch_add(1, Ordering::SeqCst);
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(5));
            }
            Ok(())
        });
        let comps = vec![
            ComponentSpec {
                name: "src".into(),
                launch: Launch::Process {
                    program: "/bin/sh".into(),
                    args: vec!["-c".into(), "sleep 30".into()],
                    stdout: None,
                },
                stage: Stage::Source,
                max_restarts: 0,
                log: None,
            },
            ComponentSpec {
                name: "app".into(),
                launch: Launch::Thread(body),
                stage: Stage::App,
                max_restarts: 0,
                log: None,
            },
        ];
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            s2.store(true, Ordering::Relaxed);
        });
        let out = Supervisor::new(comps, opts()).run(&stop, |_| {}).unwrap();
        assert!(out.interrupted);
        assert_eq!(runs.load(Ordering::SeqCst), 1);
        let stops: Vec<&str> = out
            .status
            .events
            .iter()
            .filter(|e| e.event == "stopping")
            .map(|e| e.component.as_str())
            .collect();
        assert_eq!(stops, ["app", "src"]);
        assert!(out.status.components.iter().all(|c| c.state == State::Stopped));
        // sh exits on SIGTERM: not a crash, not a restart.
        assert_eq!(out.status.components[0].restarts, 0);
    }
}
