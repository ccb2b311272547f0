//! One guidance tick as Foxglove messages: the same topics, frames and colours in a run's MCAP
//! file and in a live session (README, *Foxglove*).
//!
//! Frames: `world` is the reference frame of the paper (z up, the frame of every position and
//! velocity on the wire), `vehicle` the body frame (`/tf`: world → vehicle, the attitude
//! D^{r/b}). Topics, under a prefix (empty in a file, `/sessions/{id}` live):
//!
//! | topic | schema | when | what |
//! | --- | --- | --- | --- |
//! | `/tf` | `foxglove.FrameTransform` | every tick | world → vehicle |
//! | `/vehicle/pose` | `foxglove.PoseInFrame` | every tick | the vehicle's pose in `world` |
//! | `/vehicle/trajectory` | `foxglove.SceneUpdate` | every [`TRAJECTORY_EVERY`] s | the path flown, one point per [`TRAJECTORY_STEP`] s |
//! | `/goal` | `foxglove.SceneUpdate` | first tick | the goal ř |
//! | `/obstacles` | `foxglove.SceneUpdate` | every tick | each obstacle (sphere of radius ρ_i), its collision ball (ρ_b + ρ_i: the vehicle's centre must stay out) and the vehicle's own ball ρ_b |
//! | `/guidance/arrows` | `foxglove.SceneUpdate` | every tick | the target velocity v* and v_pref as arrows at the vehicle, 1 m per m/s |
//! | `/guidance/reference` | `foxglove.SceneUpdate` | every tick | the reference position r̄ |
//! | `/guidance/samples` | `foxglove.PointCloud` | ticks with a cloud | each velocity sample at vehicle position + v × [`CLOUD_SCALE`] s, coloured by its [`CloudClass`] (fields x, y, z, red, green, blue, alpha, class) |
//! | `/telemetry` | `ccoguide.Telemetry` | every tick | speed, rotor thrusts, clearance, outcome, t_col, tick latency, backend |
//! | `/events/collision` | `ccoguide.CollisionEvent` | each entry into a collision | which obstacle, the depth so far |
//! | `/log` | `foxglove.Log` | each collision; a collided run's end | the same as a warning line; the first contact's hindsight class (`collision_class`) |

use foxglove::messages::{
    ArrowPrimitive, Color, FrameTransform, LinePrimitive, Log, PackedElementField, Point3,
    PointCloud, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    Timestamp, Vector3 as FgVector3, line_primitive, log, packed_element_field,
};
use foxglove::{Channel, Context};
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

use crate::guidance::Outcome;
use crate::guidance::backend::Backend;

/// The reference frame.
pub const WORLD_FRAME: &str = "world";
/// The body frame.
pub const VEHICLE_FRAME: &str = "vehicle";
/// Seconds of flight a sample cloud point stands for: a sample velocity v [m/s] is drawn at the
/// vehicle's position + v × this \[s\].
pub const CLOUD_SCALE: f64 = 1.0;
/// How often the trajectory is republished \[s\].
pub const TRAJECTORY_EVERY: f64 = 0.5;
/// Spacing of the trajectory's points \[s\].
pub const TRAJECTORY_STEP: f64 = 0.1;

/// Colours (RGBA in [0, 1]), documented in the README.
pub mod colors {
    /// Obstacle `index` (0-based, in the tick's order): its colour in the PNG figures,
    /// [`crate::viz::palette::obstacle`], nearly opaque.
    #[must_use]
    pub fn obstacle(index: usize) -> [f64; 4] {
        crate::viz::palette::rgba(crate::viz::palette::obstacle(index), 0.9)
    }
    /// Obstacle `index`'s collision ball (ρ_b + ρ_i): its colour, translucent.
    #[must_use]
    pub fn collision_ball(index: usize) -> [f64; 4] {
        crate::viz::palette::rgba(crate::viz::palette::obstacle(index), 0.15)
    }
    /// The vehicle's ball (ρ_b).
    pub const VEHICLE: [f64; 4] = [0.2, 0.5, 1.0, 0.4];
    /// The goal.
    pub const GOAL: [f64; 4] = [0.2, 0.8, 0.2, 0.8];
    /// The target velocity v*.
    pub const TARGET: [f64; 4] = [0.1, 0.4, 1.0, 1.0];
    /// v_pref.
    pub const PREFERRED: [f64; 4] = [0.75, 0.75, 0.75, 1.0];
    /// The reference position r̄.
    pub const REFERENCE: [f64; 4] = [1.0, 1.0, 1.0, 0.9];
    /// The trajectory.
    pub const TRAJECTORY: [f64; 4] = [0.4, 0.8, 1.0, 1.0];
}

/// What a velocity sample of the cloud turned out to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CloudClass {
    /// Inside the CCO (some obstacle may be reached within the horizon).
    InsideCco = 0,
    /// Outside the CCO, but no heading passes the thrust test.
    NoFeasibleHeading = 1,
    /// Outside the CCO with a thrust-feasible heading (a candidate).
    Feasible = 2,
    /// The sample the guidance chose.
    Chosen = 3,
}

impl CloudClass {
    /// Every class, in the order of their `class` field values.
    pub const ALL: [Self; 4] = [
        Self::InsideCco,
        Self::NoFeasibleHeading,
        Self::Feasible,
        Self::Chosen,
    ];

    /// The class's colour (RGBA in [0, 1]).
    #[must_use]
    pub fn color(self) -> [f64; 4] {
        match self {
            Self::InsideCco => [0.9, 0.2, 0.2, 0.55],
            Self::NoFeasibleHeading => [0.6, 0.6, 0.6, 0.55],
            Self::Feasible => [0.2, 0.8, 0.3, 0.9],
            Self::Chosen => [1.0, 0.9, 0.0, 1.0],
        }
    }

    /// The name in the README and the figures.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::InsideCco => "inside the CCO",
            Self::NoFeasibleHeading => "outside, no thrust-feasible heading",
            Self::Feasible => "outside, feasible",
            Self::Chosen => "chosen",
        }
    }
}

/// A tick's velocity samples with their classes.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleCloud {
    /// The samples [m/s], reference frame (v_pref last, as the diagnostics list them).
    pub velocities_r: Vec<Vector3<f64>>,
    /// Each sample's class.
    pub classes: Vec<CloudClass>,
}

impl SampleCloud {
    /// The cloud of a tick's per-sample results: inside the CCO; outside with no feasible
    /// heading; outside and feasible; the chosen sample (`chosen`, an index into the samples).
    #[must_use]
    pub fn classify(
        velocities_r: Vec<Vector3<f64>>,
        in_cco: &[bool],
        first_feasible_heading: &[Option<usize>],
        chosen: Option<usize>,
    ) -> Self {
        let classes = in_cco
            .iter()
            .zip(first_feasible_heading)
            .enumerate()
            .map(|(i, (&inside, first))| {
                if Some(i) == chosen {
                    CloudClass::Chosen
                } else if inside {
                    CloudClass::InsideCco
                } else if first.is_none() {
                    CloudClass::NoFeasibleHeading
                } else {
                    CloudClass::Feasible
                }
            })
            .collect();
        Self {
            velocities_r,
            classes,
        }
    }

    /// Samples per class, in [`CloudClass::ALL`] order.
    #[must_use]
    pub fn counts(&self) -> [usize; 4] {
        let mut n = [0; 4];
        for c in &self.classes {
            n[*c as usize] += 1;
        }
        n
    }
}

/// An obstacle as a tick shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleView {
    /// Its id (a session's, or the scenario's index).
    pub id: String,
    /// Position \[m\], reference frame.
    pub position_r: Vector3<f64>,
    /// Radius ρ_i \[m\].
    pub radius: f64,
}

/// Everything one tick shows.
#[derive(Clone, Debug)]
pub struct TickFrame<'a> {
    /// Time \[s\] (the log time).
    pub t: f64,
    /// Vehicle position \[m\].
    pub position_r: Vector3<f64>,
    /// Vehicle velocity [m/s].
    pub velocity_r: Vector3<f64>,
    /// Attitude D^{r/b}.
    pub attitude_rb: UnitQuaternion<f64>,
    /// The vehicle's radius ρ_b \[m\].
    pub vehicle_radius: f64,
    /// The goal ř \[m\].
    pub goal_r: Vector3<f64>,
    /// The obstacles seen at the tick.
    pub obstacles: &'a [ObstacleView],
    /// v* [m/s].
    pub target_velocity_r: Vector3<f64>,
    /// ψ* \[rad\].
    pub target_heading: f64,
    /// v_pref [m/s].
    pub preferred_velocity_r: Vector3<f64>,
    /// r̄ \[m\].
    pub reference_r: Vector3<f64>,
    /// How the tick ended.
    pub outcome: Outcome,
    /// t_col of the choice \[s\] (`max_time_to_collision`).
    pub time_to_collision: Option<f64>,
    /// The tick's latency \[µs\].
    pub tick_latency_us: f64,
    /// Who answered.
    pub backend: Backend,
    /// Rotor thrust commands at the tick \[N\] (empty where unknown: a live session).
    pub rotor_thrust_n: &'a [f64],
    /// Lowest and highest rotor command since the last tick \[N\], where known.
    pub rotor_range_n: Option<[f64; 2]>,
    /// Smallest clearance ‖r − r_i‖ − ρ_b − ρ_i at the tick \[m\] (None without obstacles).
    pub min_clearance_m: Option<f64>,
    /// The sample cloud, on ticks evaluated exhaustively.
    pub cloud: Option<&'a SampleCloud>,
    /// Velocity samples (v_pref included), samples outside the CCO and feasible pairs (the
    /// last two known only when every pair was evaluated).
    pub counts: (usize, Option<usize>, Option<usize>),
}

/// A tick's numbers, for plots.
#[derive(Clone, Debug, foxglove::Encode)]
pub struct Telemetry {
    /// ‖v‖ [m/s].
    pub speed_mps: f64,
    /// Rotor thrust commands at the tick \[N\] (empty where unknown).
    pub rotor_thrust_n: Vec<f64>,
    /// Lowest rotor command since the last tick \[N\].
    pub rotor_thrust_low_n: Option<f64>,
    /// Highest rotor command since the last tick \[N\].
    pub rotor_thrust_high_n: Option<f64>,
    /// Smallest clearance to an obstacle \[m\].
    pub min_clearance_m: Option<f64>,
    /// `collision_free`, `max_time_to_collision` or `no_feasible_sample`.
    pub outcome: String,
    /// t_col of the choice \[s\].
    pub time_to_collision_s: Option<f64>,
    /// Tick latency \[µs\].
    pub tick_latency_us: f64,
    /// `cpu` or `gpu`.
    pub backend: String,
    /// ‖v*‖ [m/s].
    pub target_speed_mps: f64,
    /// ψ* \[rad\].
    pub target_heading_rad: f64,
    /// Velocity samples, v_pref included.
    pub velocity_samples: u32,
    /// Velocity samples outside the CCO (on ticks that evaluated every pair).
    pub outside_cco: Option<u32>,
    /// Feasible (velocity, heading) pairs (on ticks that evaluated every pair).
    pub feasible_pairs: Option<u64>,
}

/// An entry into a collision.
#[derive(Clone, Debug, foxglove::Encode)]
pub struct CollisionEvent {
    /// The obstacle's id.
    pub obstacle: String,
    /// Clearance at the entry \[m\] (≤ 0).
    pub clearance_m: f64,
}

/// Nanoseconds of `t` \[s\] (negative times clamp to 0).
#[must_use]
pub fn log_time(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn stamp(t: f64) -> Option<Timestamp> {
    Some(Timestamp::saturating_from_epoch_secs_f64(t.max(0.0)))
}

fn color(c: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

fn vec3(v: &Vector3<f64>) -> Option<FgVector3> {
    Some(FgVector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    })
}

fn quat(q: &UnitQuaternion<f64>) -> Option<Quaternion> {
    Some(Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    })
}

fn pose_at(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Option<Pose> {
    Some(Pose {
        position: vec3(p),
        orientation: quat(q),
    })
}

fn sphere(center: &Vector3<f64>, radius: f64, rgba: [f64; 4]) -> SpherePrimitive {
    // A sphere primitive's size is its diameter.
    let d = 2.0 * radius;
    SpherePrimitive {
        pose: pose_at(center, &UnitQuaternion::identity()),
        size: vec3(&Vector3::new(d, d, d)),
        color: color(rgba),
    }
}

/// An arrow from `from` along `v`, `v`'s norm long (1 m per m/s).
fn arrow(from: &Vector3<f64>, v: &Vector3<f64>, rgba: [f64; 4]) -> Option<ArrowPrimitive> {
    let n = v.norm();
    if n < 1e-9 {
        return None;
    }
    let q = UnitQuaternion::rotation_between(&Vector3::x(), &(v / n)).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    });
    let head = (0.25 * n).min(0.4);
    Some(ArrowPrimitive {
        pose: pose_at(from, &q),
        shaft_length: (n - head).max(0.0),
        shaft_diameter: 0.05,
        head_length: head,
        head_diameter: 0.15,
        color: color(rgba),
    })
}

fn entity(t: f64, frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(t),
        frame_id: frame.to_owned(),
        id: id.to_owned(),
        ..SceneEntity::default()
    }
}

/// The per-cloud-point layout: x, y, z (f32), red, green, blue, alpha, class (u8), 3 bytes of
/// padding.
const CLOUD_STRIDE: usize = 20;

fn cloud_message(t: f64, frame: &TickFrame<'_>, cloud: &SampleCloud) -> PointCloud {
    let mut data = Vec::with_capacity(cloud.velocities_r.len() * CLOUD_STRIDE);
    for (v, class) in cloud.velocities_r.iter().zip(&cloud.classes) {
        let p = frame.position_r + v * CLOUD_SCALE;
        for x in [p.x, p.y, p.z] {
            data.extend_from_slice(&(x as f32).to_le_bytes());
        }
        let c = class.color();
        data.extend(c.iter().map(|x| (x * 255.0).round() as u8));
        data.push(*class as u8);
        data.extend_from_slice(&[0, 0, 0]);
    }
    let field =
        |name: &str, offset: u32, t: packed_element_field::NumericType| PackedElementField {
            name: name.to_owned(),
            offset,
            r#type: t as i32,
        };
    use packed_element_field::NumericType::{Float32, Uint8};
    PointCloud {
        timestamp: stamp(t),
        frame_id: WORLD_FRAME.to_owned(),
        pose: pose_at(&Vector3::zeros(), &UnitQuaternion::identity()),
        point_stride: CLOUD_STRIDE as u32,
        fields: vec![
            field("x", 0, Float32),
            field("y", 4, Float32),
            field("z", 8, Float32),
            field("red", 12, Uint8),
            field("green", 13, Uint8),
            field("blue", 14, Uint8),
            field("alpha", 15, Uint8),
            field("class", 16, Uint8),
        ],
        data: data.into(),
    }
}

/// The channels of one scene (a run, or a live session), under a topic prefix.
pub struct SceneChannels {
    tf: Channel<FrameTransform>,
    pose: Channel<PoseInFrame>,
    trajectory: Channel<SceneUpdate>,
    goal: Channel<SceneUpdate>,
    obstacles: Channel<SceneUpdate>,
    arrows: Channel<SceneUpdate>,
    reference: Channel<SceneUpdate>,
    samples: Channel<PointCloud>,
    telemetry: Channel<Telemetry>,
    collisions: Channel<CollisionEvent>,
    log: Channel<Log>,
    /// The decimated path flown, and when it was last published \[s\].
    path: Vec<Point3>,
    published_path: Option<f64>,
    goal_sent: bool,
}

impl std::fmt::Debug for SceneChannels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneChannels")
            .field("prefix", &self.tf.topic().trim_end_matches("/tf"))
            .finish_non_exhaustive()
    }
}

impl SceneChannels {
    /// The channels under `prefix` (`""` in a run's file, `/sessions/{id}` live) in `ctx`.
    #[must_use]
    pub fn new(ctx: &Arc<Context>, prefix: &str) -> Self {
        let at = |topic: &str| ctx.channel_builder(format!("{prefix}{topic}"));
        Self {
            tf: at("/tf").build(),
            pose: at("/vehicle/pose").build(),
            trajectory: at("/vehicle/trajectory").build(),
            goal: at("/goal").build(),
            obstacles: at("/obstacles").build(),
            arrows: at("/guidance/arrows").build(),
            reference: at("/guidance/reference").build(),
            samples: at("/guidance/samples").build(),
            telemetry: at("/telemetry").build(),
            collisions: at("/events/collision").build(),
            log: at("/log").build(),
            path: Vec::new(),
            published_path: None,
            goal_sent: false,
        }
    }

    /// Whether any sink (a file, a connected client) takes this scene's per-tick topics: when
    /// none does, a tick costs no more than this check.
    #[must_use]
    pub fn watched(&self) -> bool {
        self.tf.has_sinks()
            || self.obstacles.has_sinks()
            || self.telemetry.has_sinks()
            || self.samples.has_sinks()
            || self.pose.has_sinks()
    }

    /// Logs tick `f` (log time: its `t`).
    pub fn tick(&mut self, f: &TickFrame<'_>) {
        let (t, at) = (f.t, log_time(f.t));
        // The path keeps one point per TRAJECTORY_STEP, whether or not anyone watches.
        let due_point = self
            .path
            .last()
            .is_none_or(|_| (t / TRAJECTORY_STEP).floor() as usize >= self.path.len());
        if due_point {
            self.path.push(Point3 {
                x: f.position_r.x,
                y: f.position_r.y,
                z: f.position_r.z,
            });
        }
        if !self.watched() {
            return;
        }
        self.tf.log_with_time(
            &FrameTransform {
                timestamp: stamp(t),
                parent_frame_id: WORLD_FRAME.to_owned(),
                child_frame_id: VEHICLE_FRAME.to_owned(),
                translation: vec3(&f.position_r),
                rotation: quat(&f.attitude_rb),
            },
            at,
        );
        self.pose.log_with_time(
            &PoseInFrame {
                timestamp: stamp(t),
                frame_id: WORLD_FRAME.to_owned(),
                pose: pose_at(&f.position_r, &f.attitude_rb),
            },
            at,
        );
        if !self.goal_sent {
            self.goal_sent = true;
            let mut goal = entity(t, WORLD_FRAME, "goal");
            goal.spheres.push(sphere(&f.goal_r, 0.5, colors::GOAL));
            self.goal.log_with_time(
                &SceneUpdate {
                    entities: vec![goal],
                    ..SceneUpdate::default()
                },
                at,
            );
        }
        if self
            .published_path
            .is_none_or(|last| t - last >= TRAJECTORY_EVERY - 1e-9)
        {
            self.published_path = Some(t);
            let mut e = entity(t, WORLD_FRAME, "trajectory");
            e.lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: pose_at(&Vector3::zeros(), &UnitQuaternion::identity()),
                thickness: 0.05,
                scale_invariant: false,
                points: self.path.clone(),
                color: color(colors::TRAJECTORY),
                ..LinePrimitive::default()
            });
            self.trajectory.log_with_time(
                &SceneUpdate {
                    entities: vec![e],
                    ..SceneUpdate::default()
                },
                at,
            );
        }
        let mut entities: Vec<SceneEntity> = f
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let mut e = entity(t, WORLD_FRAME, &format!("obstacle/{}", o.id));
                e.spheres
                    .push(sphere(&o.position_r, o.radius, colors::obstacle(i)));
                e.spheres.push(sphere(
                    &o.position_r,
                    o.radius + f.vehicle_radius,
                    colors::collision_ball(i),
                ));
                e
            })
            .collect();
        let mut body = entity(t, VEHICLE_FRAME, "vehicle");
        body.frame_locked = true;
        body.spheres
            .push(sphere(&Vector3::zeros(), f.vehicle_radius, colors::VEHICLE));
        entities.push(body);
        self.obstacles.log_with_time(
            &SceneUpdate {
                entities,
                ..SceneUpdate::default()
            },
            at,
        );
        let mut arrows = entity(t, WORLD_FRAME, "arrows");
        arrows.arrows.extend(
            [
                arrow(&f.position_r, &f.target_velocity_r, colors::TARGET),
                arrow(&f.position_r, &f.preferred_velocity_r, colors::PREFERRED),
            ]
            .into_iter()
            .flatten(),
        );
        self.arrows.log_with_time(
            &SceneUpdate {
                entities: vec![arrows],
                ..SceneUpdate::default()
            },
            at,
        );
        let mut reference = entity(t, WORLD_FRAME, "reference");
        reference
            .spheres
            .push(sphere(&f.reference_r, 0.08, colors::REFERENCE));
        self.reference.log_with_time(
            &SceneUpdate {
                entities: vec![reference],
                ..SceneUpdate::default()
            },
            at,
        );
        if let Some(cloud) = f.cloud {
            self.samples.log_with_time(&cloud_message(t, f, cloud), at);
        }
        self.telemetry.log_with_time(
            &Telemetry {
                speed_mps: f.velocity_r.norm(),
                rotor_thrust_n: f.rotor_thrust_n.to_vec(),
                rotor_thrust_low_n: f.rotor_range_n.map(|r| r[0]),
                rotor_thrust_high_n: f.rotor_range_n.map(|r| r[1]),
                min_clearance_m: f.min_clearance_m,
                outcome: f.outcome.name().to_owned(),
                time_to_collision_s: f.time_to_collision,
                tick_latency_us: f.tick_latency_us,
                backend: f.backend.name().to_owned(),
                target_speed_mps: f.target_velocity_r.norm(),
                target_heading_rad: f.target_heading,
                velocity_samples: f.counts.0 as u32,
                outside_cco: f.counts.1.map(|n| n as u32),
                feasible_pairs: f.counts.2.map(|n| n as u64),
            },
            at,
        );
    }

    /// Logs an entry into a collision with obstacle `obstacle` at `t` \[s\], clearance
    /// `clearance_m` \[m\].
    pub fn collision(&self, t: f64, obstacle: &str, clearance_m: f64) {
        let at = log_time(t);
        self.collisions.log_with_time(
            &CollisionEvent {
                obstacle: obstacle.to_owned(),
                clearance_m,
            },
            at,
        );
        self.log.log_with_time(
            &Log {
                timestamp: stamp(t),
                level: log::Level::Warning as i32,
                message: format!(
                    "collision with obstacle {obstacle} (clearance {clearance_m:.3} m)"
                ),
                name: "ccoguide".to_owned(),
                ..Log::default()
            },
            at,
        );
    }

    /// Logs `message` on `/log` at `t` \[s\] (level info).
    pub fn note(&self, t: f64, message: String) {
        self.log.log_with_time(
            &Log {
                timestamp: stamp(t),
                level: log::Level::Info as i32,
                message,
                name: "ccoguide".to_owned(),
                ..Log::default()
            },
            log_time(t),
        );
    }

    /// Closes every channel (a live session that ended: clients see them unadvertised).
    pub fn close(&self) {
        self.tf.close();
        self.pose.close();
        self.trajectory.close();
        self.goal.close();
        self.obstacles.close();
        self.arrows.close();
        self.reference.close();
        self.samples.close();
        self.telemetry.close();
        self.collisions.close();
        self.log.close();
    }
}
