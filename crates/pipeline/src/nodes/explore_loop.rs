//! Closed-loop exploration (issue #17): the explore node commands the robot to each
//! next-best view and keeps mapping while the robot moves.
//!
//! With a `goal` stream (`[[apps]] goal = "goal"`, `syncscan node explore --goal goal`) the
//! node writes goals to `<prefix>.<goal>` and reads the robot's answers from
//! `<prefix>.<goal>.status` (the `sim_robot` driver's [`GoalLink`](syncscan_sensors::bridge::goals)
//! in the bridge process; two processes under the supervisor). The loop:
//! 1. **Map, always.** Every `interval` the newest range frame (latest pattern) is placed at its
//!    stamp with the robot's pose stream (every sample, fifo, interpolated in a track) and inserted, also while
//!    the robot moves: the scanner measures during the motion.
//! 2. **Plan** from the map so far: the candidates of the work-cell arm's reach ranked by
//!    expected information gain, as `syncscan explore` scores them; the goal sent is the best
//!    one's flange pose (`world_T_sensor * sensor_T_local`).
//! 3. **Command and wait for the answer.** A `refused` or `error` answer (outside the robot's
//!    workspace, a goal that does not decode) is counted with its message, and the planner
//!    proposes the next-best view of the same plan at once. No answer within [`STATUS_TIMEOUT`] counts as a timeout
//!    and the planner proposes again.
//! 4. **Arrive.** At the move's arrival time the robot's first pose sample at or after it is
//!    compared with the goal (the arrival error, [`ARRIVAL_BOUND_MM`] / [`ARRIVAL_BOUND_DEG`]
//!    is the stated bound); the view counts as executed once a range frame stamped after the
//!    arrival is in the map, then the loop plans again.
//!
//! The node's stats (`apps.<name>` in `summary.json`) carry `views_executed`, `explored`,
//! `explored_over_time` (`[seconds, fraction]` pairs, stamps on the run's clock),
//! `view_times_s` (when each view was executed), the goals refused, in error and timed out
//! (with the last messages) and the largest arrival errors.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::SeedableRng;
use serde_json::json;
use syncscan_apps::explore::{
    look_at, Exploration, ExploreConfig, GridSpec, NbvPlanner, OccupancyMap, OccupancyParams, Reach, ViewModel,
};
use syncscan_core::{Pose, SensorKind, Stamp};
use syncscan_sensors::bridge::goals::{encode_goal, status_topic, GoalStatus};
use syncscan_sensors::sim::{COMMANDED_HOME_EYE, COMMANDED_HOME_TARGET};
use syncscan_shm::{LatestReader, ReaderOptions, Writer, WriterOptions};

use super::explore::{thin, ExploreArgs, LiveFrames};
use super::{NodeCtx, NodeError, NodeReport, StatsWriter};

/// How long the planner waits for the robot's answer to a goal.
pub const STATUS_TIMEOUT: Duration = Duration::from_secs(2);
/// How long after a move's arrival the planner waits for a range frame from the goal.
const VIEW_TIMEOUT: Duration = Duration::from_secs(3);
/// The stated bound on the arrival position error, mm.
pub const ARRIVAL_BOUND_MM: f64 = 1.0;
/// The stated bound on the arrival orientation error, degrees.
pub const ARRIVAL_BOUND_DEG: f64 = 0.1;
/// Candidate views scored per plan (as `syncscan explore`).
const CANDIDATES: usize = 100;
/// Messages of refused goals kept for the stats.
const KEEP_MESSAGES: usize = 5;
/// At most one `explored_over_time` point per this many seconds (plus one per executed view).
const CURVE_STEP_S: f64 = 0.5;

/// Why an app's `goal` was refused (config validation, [`check_goal`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GoalError {
    /// The app is not an explore node.
    #[error("applies to explore nodes only")]
    NotExplore,
    /// The name is not a stream name.
    #[error("{0:?} is not a stream name (letters, digits, '_', '-')")]
    NotAStreamName(String),
    /// A sensor of the pipeline already writes that stream.
    #[error("{0:?} is already a stream of the pipeline")]
    StreamTaken(String),
}

/// Checks an app's `goal` (config validation): only explore nodes take one, and it must be a
/// stream name that no sensor uses.
pub fn check_goal(goal: &str, is_explore: bool, streams: &BTreeMap<String, SensorKind>) -> Result<String, GoalError> {
    if !is_explore {
        return Err(GoalError::NotExplore);
    }
    if goal.is_empty() || !goal.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        return Err(GoalError::NotAStreamName(goal.to_string()));
    }
    if streams.contains_key(goal) {
        return Err(GoalError::StreamTaken(goal.to_string()));
    }
    Ok(goal.to_string())
}

/// Where the loop is.
#[derive(Clone, Debug)]
enum Phase {
    /// Waiting for the first frame at the home view.
    Home,
    /// Ready to plan.
    Plan,
    /// A goal was sent; waiting for the robot's answer.
    Sent { id: u64, flange: Pose, at: Instant },
    /// The robot is moving to the goal.
    Moving { flange: Pose, arrive: Stamp },
    /// Arrived (`measured` once a pose sample after the arrival was compared); waiting for a
    /// range frame from the goal.
    Arrived {
        arrive: Stamp,
        flange: Pose,
        measured: bool,
        since: Instant,
    },
}

/// Counts and figures of the loop.
#[derive(Debug, Default)]
struct Tally {
    views_executed: u64,
    goals_sent: u64,
    refused: u64,
    errors: u64,
    timeouts: u64,
    no_candidate: u64,
    views_without_frame: u64,
    arrival_mm: Vec<f64>,
    arrival_deg: Vec<f64>,
    messages: Vec<String>,
    plan_seconds: f64,
    view_times: Vec<f64>,
}

impl Tally {
    fn message(&mut self, m: String) {
        if self.messages.len() == KEEP_MESSAGES {
            self.messages.remove(0);
        }
        self.messages.push(m);
    }
}

fn app_err(e: impl std::fmt::Display) -> NodeError {
    NodeError::App(e.to_string())
}

/// Runs closed-loop exploration (see the [module docs](self)) until stop or until the range
/// stream closes.
pub fn run(args: &ExploreArgs, goal: &str, ctx: &NodeCtx) -> Result<NodeReport, NodeError> {
    let mut live = LiveFrames::open(ctx, &args.range, &args.pose)?;
    let sensor_t_local = live.local_t_sensor().inverse();
    let spec = GridSpec::covering([-2.0, -2.0, 0.0], [2.0, 2.0, 2.0], args.resolution_mm * 1e-3).map_err(app_err)?;
    let map = OccupancyMap::new(spec, OccupancyParams::default()).map_err(app_err)?;
    let (model, nu, nv) = live.model();
    let stride = (nu.max(nv) / 40).max(1);
    let view = ViewModel::from_range_model(model, nu, nv, stride, 0.2, 4.0, 0.2).map_err(app_err)?;
    let home =
        look_at(COMMANDED_HOME_EYE, COMMANDED_HOME_TARGET).ok_or_else(|| NodeError::Config("home view".into()))?;
    // The exploration keeps the map; this node ranks the candidates itself, so that after a
    // refusal it proposes the next-best of the same plan.
    let mut planner = NbvPlanner::new(view.clone());
    let reach = Reach::workcell_arm();
    let candidates = args.candidates.max(CANDIDATES);
    let mut rng = StdRng::seed_from_u64(1);
    let mut ranked: Vec<Pose> = Vec::new();
    let mut exploration = Exploration::new(
        map,
        NbvPlanner::new(view),
        reach,
        ExploreConfig {
            candidates,
            look_height: 1.5,
            home,
            seed: 1,
        },
    )
    .map_err(|e| NodeError::Config(e.to_string()))?;

    let goal_topic = ctx.topic(goal);
    let mut goals: Writer = WriterOptions::new(goal_topic.as_str())
        .slots(8)
        .capacity(512)
        .create()
        .map_err(|e| NodeError::Buffer {
            topic: goal_topic.clone(),
            detail: e.to_string(),
        })?;
    let st_topic = status_topic(&goal_topic);
    ctx.wait_for(&st_topic)?;
    let mut status = LatestReader::open(&st_topic, ReaderOptions::default()).map_err(|e| NodeError::Buffer {
        topic: st_topic.clone(),
        detail: e.to_string(),
    })?;
    let mut last_status: Option<u64> = None;

    let mut report = NodeReport::new("explore");
    report.inputs.extend(live.inputs());
    let mut stats = StatsWriter::new(ctx.stats.clone());
    let mut tally = Tally::default();
    let mut phase = Phase::Home;
    let mut next_id = 0u64;
    let mut last_update: Option<Instant> = None;
    let mut curve: Vec<(f64, f64)> = Vec::new();
    let mut explored = 0.0;
    loop {
        let finishing = ctx.stopped() || live.range_closed;
        live.poll_pose(ctx, &mut report)?;

        // 1. Map: the newest frame every interval, and at once when a view waits for one.
        let want_view_frame = matches!(phase, Phase::Home | Phase::Arrived { .. });
        if want_view_frame || last_update.is_none_or(|t| t.elapsed() >= args.interval) {
            if let Some((stamp, pose, mut batch)) = live.newest(ctx, &mut report)? {
                last_update = Some(Instant::now());
                thin(&mut batch, args.max_points);
                explored = exploration.integrate(pose, None, &batch).map_err(app_err)?.explored;
                let t = stamp.as_secs_f64();
                let view_done = match &phase {
                    Phase::Home => true,
                    Phase::Arrived { arrive, measured, .. } => *measured && stamp > *arrive,
                    _ => false,
                };
                if view_done || curve.last().is_none_or(|l| t - l.0 >= CURVE_STEP_S) {
                    curve.push((t, explored));
                }
                if view_done {
                    // A new view: plan afresh from the map so far.
                    ranked.clear();
                    if matches!(phase, Phase::Arrived { .. }) {
                        tally.views_executed += 1;
                        tally.view_times.push(t);
                    }
                    phase = Phase::Plan;
                }
            }
        }

        // 2-4. The goal state machine.
        phase = match phase {
            Phase::Plan if !finishing => {
                if ranked.is_empty() {
                    let t0 = Instant::now();
                    let map = exploration.map();
                    let c = reach.sample(map, candidates, 1.5, &mut rng).map_err(app_err)?;
                    // Best last (popped first); only views that gain something.
                    ranked = planner.rank(map, &c).into_iter().rev().map(|(k, _)| c[k]).collect();
                    tally.plan_seconds += t0.elapsed().as_secs_f64();
                }
                match ranked.pop() {
                    Some(world_t_sensor) => {
                        let flange = world_t_sensor.compose(&sensor_t_local);
                        let id = next_id;
                        next_id += 1;
                        let now = ctx.clock.now();
                        let mut loan = goals.loan().map_err(app_err)?;
                        let n = encode_goal(id, &flange, now, loan.buf_mut()).map_err(app_err)?;
                        loan.publish(n, now).map_err(app_err)?;
                        tally.goals_sent += 1;
                        Phase::Sent {
                            id,
                            flange,
                            at: Instant::now(),
                        }
                    }
                    None => {
                        // Nothing reachable is known free yet: map the next frame, then retry.
                        tally.no_candidate += 1;
                        Phase::Home
                    }
                }
            }
            Phase::Sent { id, flange, at } => {
                let answer = match status.latest() {
                    Ok(Some(l)) if last_status != Some(l.seq()) => {
                        last_status = Some(l.seq());
                        Some(GoalStatus::decode(l.bytes()))
                    }
                    Ok(_) => None,
                    Err(e) => {
                        return Err(NodeError::Buffer {
                            topic: st_topic.clone(),
                            detail: e.to_string(),
                        })
                    }
                };
                match answer {
                    Some(Ok(s)) if s.goal == id => match (s.state.as_str(), s.arrive_ns) {
                        ("accepted", Some(arrive)) => Phase::Moving {
                            flange,
                            arrive: Stamp(arrive),
                        },
                        (state, _) => {
                            if state == "refused" {
                                tally.refused += 1;
                            } else {
                                tally.errors += 1;
                            }
                            let m = s.error.unwrap_or_else(|| format!("goal {id}: {state}"));
                            tracing::warn!("robot: {m}; planning the next view");
                            tally.message(m);
                            // The next-best of the same plan.
                            Phase::Plan
                        }
                    },
                    Some(Ok(_)) => Phase::Sent { id, flange, at },
                    Some(Err(m)) => {
                        tally.errors += 1;
                        tracing::warn!("{m}");
                        tally.message(m);
                        Phase::Sent { id, flange, at }
                    }
                    None if at.elapsed() >= STATUS_TIMEOUT => {
                        tally.timeouts += 1;
                        let m = format!(
                            "goal {id}: no answer from the robot within {:.1} s",
                            STATUS_TIMEOUT.as_secs_f64()
                        );
                        tracing::warn!("{m}");
                        tally.message(m);
                        Phase::Plan
                    }
                    None => Phase::Sent { id, flange, at },
                }
            }
            Phase::Moving { flange, arrive } if ctx.clock.now() >= arrive => Phase::Arrived {
                arrive,
                flange,
                measured: false,
                since: Instant::now(),
            },
            Phase::Arrived {
                arrive,
                flange,
                measured: false,
                since,
            } => match live.pose_at_or_after(arrive) {
                Some(p) => {
                    let (dt, da) = p.distance(&flange);
                    tally.arrival_mm.push(dt * 1e3);
                    tally.arrival_deg.push(da.to_degrees());
                    if dt * 1e3 > ARRIVAL_BOUND_MM || da.to_degrees() > ARRIVAL_BOUND_DEG {
                        tracing::warn!(
                            "robot arrived {:.2} mm / {:.3} deg from its goal (bound {ARRIVAL_BOUND_MM} mm / {ARRIVAL_BOUND_DEG} deg)",
                            dt * 1e3,
                            da.to_degrees()
                        );
                    }
                    Phase::Arrived {
                        arrive,
                        flange,
                        measured: true,
                        since,
                    }
                }
                None if since.elapsed() >= VIEW_TIMEOUT => {
                    tally.message(format!(
                        "no robot pose after the arrival at {:.3} s",
                        arrive.as_secs_f64()
                    ));
                    Phase::Plan
                }
                None => Phase::Arrived {
                    arrive,
                    flange,
                    measured: false,
                    since,
                },
            },
            Phase::Arrived { since, .. } if since.elapsed() >= VIEW_TIMEOUT => {
                tally.views_without_frame += 1;
                Phase::Plan
            }
            other => other,
        };

        let max = |v: &[f64]| v.iter().copied().fold(0.0f64, f64::max);
        let (points, secs) = exploration.insert_totals();
        report.extra = json!({
            "closed_loop": true,
            "goal_stream": goal,
            "views_executed": tally.views_executed,
            "views": exploration.views().len(),
            "explored": explored,
            "explored_over_time": curve,
            "view_times_s": tally.view_times,
            "goals_sent": tally.goals_sent,
            "goals_refused": tally.refused,
            "goal_errors": tally.errors,
            "goal_timeouts": tally.timeouts,
            "plans_without_candidate": tally.no_candidate,
            "views_without_frame": tally.views_without_frame,
            "goal_messages": tally.messages,
            "arrival_error_mm_max": max(&tally.arrival_mm),
            "arrival_error_deg_max": max(&tally.arrival_deg),
            "arrival_bound_mm": ARRIVAL_BOUND_MM,
            "arrival_bound_deg": ARRIVAL_BOUND_DEG,
            "arrivals_within_bound": tally.arrival_mm.iter().zip(&tally.arrival_deg)
                .filter(|(m, d)| **m <= ARRIVAL_BOUND_MM && **d <= ARRIVAL_BOUND_DEG).count(),
            "plan_seconds": tally.plan_seconds,
            "insert_points_per_s": if secs > 0.0 { points as f64 / secs } else { 0.0 },
            "max_points": args.max_points,
            "frames_without_pose": live.unposed,
        });
        stats.maybe_write(&mut report, finishing)?;
        if finishing {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(report)
}

/// The report's plot of a closed-loop explore node's stats (`explored_over_time`, the
/// executed views as marks); `None` for other apps.
pub fn explored_plot(app: &str, extra: &serde_json::Value) -> Option<syncscan_report::Series> {
    extra.get("views_executed")?;
    let curve: Vec<(f64, f64)> = serde_json::from_value(extra.get("explored_over_time")?.clone()).ok()?;
    let marks: Vec<f64> = extra
        .get("view_times_s")
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default();
    let refused = extra.get("goals_refused").and_then(|v| v.as_u64()).unwrap_or(0);
    let last = curve.last().map_or(0.0, |c| c.1);
    Some(syncscan_report::Series {
        title: format!("{app}: explored over time"),
        x_label: "time (s)".into(),
        y_label: "explored (%)".into(),
        points: curve.iter().map(|(t, x)| (*t, 100.0 * x)).collect(),
        caption: format!(
            "{:.1} % explored after {} executed views (dashed: a view executed); {refused} goals refused",
            100.0 * last,
            marks.len()
        ),
        marks,
    })
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::config::{builtin_path, builtin_text, NodeKind, Pipeline, WORKCELL_TOML};

    #[test]
    fn the_workcell_pipeline_commands_the_robot() {
        let path = builtin_path("workcell");
        assert_eq!(builtin_text(&path), WORKCELL_TOML);
        let p = Pipeline::parse(&path, WORKCELL_TOML).unwrap();
        assert_eq!((p.scene.as_str(), p.motion.as_str()), ("workcell", "commanded"));
        let explore = p.apps.iter().find(|a| a.node == NodeKind::Explore).unwrap();
        assert_eq!(explore.goal.as_deref(), Some("goal"));
        // The built-in modeller is what any other name gives.
        assert_eq!(builtin_text(&builtin_path("modeller")), crate::config::MODELLER_TOML);
    }

    #[test]
    fn goal_mistakes_are_errors_naming_the_field() {
        let bad = |from: &str, to: &str| {
            let text = WORKCELL_TOML.replacen(from, to, 1);
            assert_ne!(text, WORKCELL_TOML, "{from}");
            Pipeline::parse(Path::new("w.toml"), &text).unwrap_err().to_string()
        };
        let e = bad("goal = \"goal\"\ninputs", "goal = \"tof\"\ninputs");
        assert!(e.contains("apps[0].goal") && e.contains("already a stream"), "{e}");
        let e = bad("goal = \"goal\"\ninputs", "goal = \"a b\"\ninputs");
        assert!(e.contains("not a stream name"), "{e}");
        // The robot's goal needs the commanded motion.
        let e = bad("motion = \"commanded\"", "motion = \"robot\"");
        assert!(e.contains("commanded"), "{e}");
        let e = bad("motion = \"commanded\"", "motion = \"flying\"");
        assert!(e.contains("sweep, robot or commanded"), "{e}");
    }

    #[test]
    fn max_points_defaults_to_a_whole_tof_frame_and_is_checked() {
        let p = Pipeline::parse(&builtin_path("workcell"), WORKCELL_TOML).unwrap();
        let explore = p.apps.iter().find(|a| a.node == NodeKind::Explore).unwrap();
        assert_eq!(explore.max_points, crate::config::DEFAULT_EXPLORE_MAX_POINTS);
        assert!(explore.max_points >= 160 * 120);
        let with = |v: &str| {
            WORKCELL_TOML.replacen(
                "goal = \"goal\"\ninputs",
                &format!("goal = \"goal\"\nmax_points = {v}\ninputs"),
                1,
            )
        };
        let p = Pipeline::parse(Path::new("w.toml"), &with("4000")).unwrap();
        assert_eq!(
            p.apps.iter().find(|a| a.node == NodeKind::Explore).unwrap().max_points,
            4000
        );
        let e = Pipeline::parse(Path::new("w.toml"), &with("0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("apps[0].max_points") && e.contains("between 1 and"), "{e}");
        // Only explore nodes take it.
        let text =
            crate::config::MODELLER_TOML.replacen("node = \"surface\"", "node = \"surface\"\nmax_points = 10", 1);
        assert_ne!(text, crate::config::MODELLER_TOML);
        let e = Pipeline::parse(Path::new("m.toml"), &text).unwrap_err().to_string();
        assert!(e.contains("max_points") && e.contains("explore nodes only"), "{e}");
    }

    #[test]
    fn thinning_keeps_a_frame_within_the_cap_whole() {
        let batch = |n: usize| syncscan_core::PointBatch {
            origin: [0.0; 3],
            points: (0..n).map(|i| [i as f32, 0.0, 0.0]).collect(),
            intensity: Vec::new(),
        };
        let mut b = batch(19_200);
        super::thin(&mut b, crate::config::DEFAULT_EXPLORE_MAX_POINTS);
        assert_eq!(b.points.len(), 19_200);
        super::thin(&mut b, 5000);
        // Every 4th point: 4800, evenly spread over the frame.
        assert_eq!(b.points.len(), 4800);
        assert_eq!((b.points[1][0], b.points[4799][0]), (4.0, 19_196.0));
    }

    #[test]
    fn the_plot_shows_the_curve_and_the_views() {
        let extra = serde_json::json!({
            "views_executed": 2,
            "explored_over_time": [[1.0, 0.1], [2.0, 0.2], [3.0, 0.3]],
            "view_times_s": [2.0, 3.0],
            "goals_refused": 1,
        });
        let s = super::explored_plot("explore", &extra).unwrap();
        assert_eq!(s.points, vec![(1.0, 10.0), (2.0, 20.0), (3.0, 30.0)]);
        assert_eq!(s.marks, vec![2.0, 3.0]);
        assert!(
            s.caption.contains("30.0 % explored after 2 executed views"),
            "{}",
            s.caption
        );
        assert!(s.caption.contains("1 goals refused"));
        // An open-loop explore node (no views_executed) has no such plot.
        assert!(super::explored_plot("explore", &serde_json::json!({ "explored": 0.1 })).is_none());
    }
}
