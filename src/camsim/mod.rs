//! camsim: a synthetic top camera. It renders a scenario (docs/camsim.md) frame by frame —
//! the fixed parts, then each part carried in by a hand and forearm, put down at its true
//! pose, the hand withdrawing, the scene standing still — with sensor noise and a drifting,
//! flickering light, as frames of the frames.md contract. `CamSim::render_next` is pure (a
//! stepped clock: frame k is stamped k/fps after the start however fast it is asked for);
//! `publish` is the iceoryx2 edge that paces it to the wall clock.

mod render;
mod scenario;

pub use render::{cast_static, Layer, PixelRect, Primitive, Rays, Shading, Solid};
pub use scenario::{
    Lighting, Noise, Scenario, ScenarioError, ScenarioPart, Timing, SCENARIO_FORMAT,
};

use crate::frames::{FrameHeader, FramePublisher, TransportError};
use crate::geometry::Pose;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use render::{cast_into, screen_rect};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Stamp of frame 0 on the stepped clock (2023-11-14T22:13:20Z), fixed so runs repeat.
pub const STEPPED_EPOCH_NS: u64 = 1_700_000_000_000_000_000;

const SKIN: [f32; 3] = [205.0, 150.0, 120.0];

/// Where the demonstration stands at one instant.
#[derive(Debug, Clone)]
pub struct Moment {
    /// How many of the scenario's parts lie at their true poses.
    pub placed: usize,
    /// Fingertip position and the horizontal direction the arm comes from.
    pub hand: Option<(Point3<f64>, Vector3<f64>)>,
    /// A part in the hand: its index and current pose.
    pub carried: Option<(usize, Pose)>,
}

pub struct CamSim {
    scenario: Scenario,
    rays: Rays,
    shading: Shading,
    frame: u64,
    start_ns: u64,
    repeat: bool,
    hold: bool,
    cached_placed: Option<usize>,
    static_layer: Layer,
    dyn_layer: Layer,
    gauss: Vec<f32>,
}

impl CamSim {
    /// A camera on the stepped clock; `repeat` starts the demonstration over at its end.
    pub fn new(scenario: Scenario, repeat: bool) -> Self {
        let rays = Rays::new(&scenario.camera);
        let l = scenario.lighting;
        let light = Vector3::from(l.light_dir).normalize();
        let n = rays.dirs.len();
        // A fixed table of standard normal values; frames index it with a fast generator.
        let mut rng = XorShift(
            0x9E37_79B9_7F4A_7C15 ^ scenario.noise.seed.wrapping_mul(0x2545_F491_4F6C_DD1D) | 1,
        );
        let gauss = (0..4096)
            .map(|_| {
                let u1 = (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
                let u2 = (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
                ((-2.0 * (u1.max(1e-300)).ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos())
                    as f32
            })
            .collect();
        CamSim {
            shading: Shading {
                light,
                ambient: l.ambient,
            },
            rays,
            frame: 0,
            start_ns: STEPPED_EPOCH_NS,
            repeat,
            hold: false,
            cached_placed: None,
            static_layer: Layer::new(n),
            dyn_layer: Layer::new(n),
            gauss,
            scenario,
        }
    }

    /// After the demonstration, go on showing the finished table (as a real camera would)
    /// instead of ending.
    pub fn set_hold(&mut self, hold: bool) {
        self.hold = hold;
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Sets the stamp of frame 0 (the live publisher uses the wall clock).
    pub fn set_start_ns(&mut self, ns: u64) {
        self.start_ns = ns;
    }

    /// Length of one pass of the demonstration, ms.
    pub fn duration_ms(&self) -> f64 {
        let t = &self.scenario.timing;
        t.lead_in_ms + self.scenario.parts.len() as f64 * placement_ms(t)
    }

    /// Frames in one pass.
    pub fn frames_per_pass(&self) -> u64 {
        (self.duration_ms() * self.scenario.fps / 1000.0).ceil() as u64 + 1
    }

    /// False once a non-repeating, non-holding demonstration is over.
    pub fn has_next(&self) -> bool {
        self.repeat || self.hold || self.frame < self.frames_per_pass()
    }

    pub fn frame_index(&self) -> u64 {
        self.frame
    }

    pub fn payload_len(&self) -> usize {
        let c = &self.scenario.camera;
        let px = c.width as usize * c.height as usize;
        px * 3 + if self.scenario.depth { px * 2 } else { 0 }
    }

    /// Scenario time of frame `k`, ms (wrapping when repeating).
    pub fn time_ms(&self, k: u64) -> f64 {
        let k = if self.repeat {
            k % self.frames_per_pass()
        } else {
            k
        };
        k as f64 * 1000.0 / self.scenario.fps
    }

    /// The state of the demonstration at scenario time `t_ms`.
    pub fn moment(&self, t_ms: f64) -> Moment {
        let t = &self.scenario.timing;
        let n = self.scenario.parts.len();
        if t_ms < t.lead_in_ms || n == 0 {
            return Moment {
                placed: 0,
                hand: None,
                carried: None,
            };
        }
        let period = placement_ms(t);
        let i = (((t_ms - t.lead_in_ms) / period).floor() as usize).min(n - 1);
        let local = t_ms - t.lead_in_ms - i as f64 * period;
        let part = &self.scenario.parts[i];
        let ty = &self.scenario.catalog.types[part.type_index];
        let top = Primitive::of_part(ty, &part.world_from_part, 0)
            .iter()
            .flat_map(|s| s.bound_corners().map(|c| c.z))
            .fold(f64::NEG_INFINITY, f64::max);
        let from = {
            let a = 2.0 * std::f64::consts::PI * (0.13 + 0.37 * i as f64);
            Vector3::new(a.cos(), a.sin(), 0.0)
        };
        let pt = part.world_from_part.translation.vector;
        let over = Point3::new(pt.x, pt.y, top + 22.0);
        let away = over + from * 650.0 + Vector3::new(0.0, 0.0, 200.0);
        let smooth = |x: f64| {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        if local < t.approach_ms {
            let f = smooth(local / t.approach_ms.max(1e-9));
            let tip = away + (over - away) * f;
            let carried = Pose::from_parts(
                Translation3::from(part.world_from_part.translation.vector + (tip - over)),
                part.world_from_part.rotation,
            );
            return Moment {
                placed: i,
                hand: Some((tip, from)),
                carried: Some((i, carried)),
            };
        }
        let local = local - t.approach_ms;
        if local < t.dwell_ms {
            // A human hand is never quite still.
            let w = 2.0 * std::f64::consts::PI * local / 170.0;
            let tip =
                over + Vector3::new(1.5 * w.sin(), 1.2 * (1.3 * w).cos(), 0.8 * (0.7 * w).sin());
            return Moment {
                placed: i + 1,
                hand: Some((tip, from)),
                carried: None,
            };
        }
        let local = local - t.dwell_ms;
        if local < t.retreat_ms {
            let f = smooth(local / t.retreat_ms.max(1e-9));
            return Moment {
                placed: i + 1,
                hand: Some((over + (away - over) * f, from)),
                carried: None,
            };
        }
        Moment {
            placed: i + 1,
            hand: None,
            carried: None,
        }
    }

    fn hand_prims(tip: &Point3<f64>, from: &Vector3<f64>) -> Vec<Primitive> {
        let wrist = tip + from * 85.0 + Vector3::new(0.0, 0.0, 25.0);
        let elbow = wrist + from * 260.0 + Vector3::new(0.0, 0.0, 110.0);
        [(tip, wrist, 22.0), (&wrist, elbow, 33.0)]
            .iter()
            .map(|(a, b, r)| {
                let seg = *b - **a;
                let rot =
                    UnitQuaternion::rotation_between(&Vector3::z(), &seg).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                Primitive {
                    solid: Solid::Capsule {
                        radius: *r,
                        length: seg.norm(),
                    },
                    world_from_solid: Pose::from_parts(Translation3::from(a.coords), rot),
                    color: SKIN,
                    part: u16::MAX,
                }
            })
            .collect()
    }

    fn ensure_static(&mut self, placed: usize) {
        if self.cached_placed == Some(placed) {
            return;
        }
        let s = &self.scenario;
        let mut prims = Vec::new();
        for p in &s.fixed {
            prims.extend(Primitive::of_part(
                &s.catalog.types[p.type_index],
                &p.world_from_part,
                u16::MAX,
            ));
        }
        for (k, p) in s.parts[..placed].iter().enumerate() {
            prims.extend(Primitive::of_part(
                &s.catalog.types[p.type_index],
                &p.world_from_part,
                k as u16,
            ));
        }
        self.static_layer = cast_static(
            &s.camera,
            &self.rays,
            &self.shading,
            s.table_z,
            s.table_color,
            &prims,
        );
        self.cached_placed = Some(placed);
    }

    /// The noiseless cast of the scene with the first `placed` parts (for training and for
    /// the vision's knowledge of the fixed parts).
    pub fn static_layer(&mut self, placed: usize) -> &Layer {
        self.ensure_static(placed);
        &self.static_layer
    }

    /// Renders the next frame into `out` (length `payload_len()`) and returns its header.
    pub fn render_next(&mut self, out: &mut [u8]) -> FrameHeader {
        let k = self.frame;
        self.frame += 1;
        let t_ms = self.time_ms(k);
        let m = self.moment(t_ms);
        self.ensure_static(m.placed);
        let cam = self.scenario.camera.clone();
        let (w, h) = (cam.width as usize, cam.height as usize);

        // What moves: hand, forearm and the part in the hand, cast over their screen box.
        let mut dynamic = Vec::new();
        if let Some((tip, from)) = &m.hand {
            dynamic.extend(Self::hand_prims(tip, from));
        }
        if let Some((i, pose)) = &m.carried {
            let ty = &self.scenario.catalog.types[self.scenario.parts[*i].type_index];
            dynamic.extend(Primitive::of_part(ty, pose, u16::MAX));
        }
        let mut rect = PixelRect {
            u0: 0,
            v0: 0,
            u1: 0,
            v1: 0,
        };
        for p in &dynamic {
            rect = rect.union(&screen_rect(&cam, p));
        }
        if !rect.is_empty() {
            for v in rect.v0..rect.v1 {
                let a = v * w + rect.u0;
                let b = v * w + rect.u1;
                self.dyn_layer.color[a..b].copy_from_slice(&self.static_layer.color[a..b]);
                self.dyn_layer.depth[a..b].copy_from_slice(&self.static_layer.depth[a..b]);
            }
            for p in &dynamic {
                cast_into(
                    &cam,
                    &self.rays,
                    &self.shading,
                    p,
                    &mut self.dyn_layer,
                    Some(rect),
                );
            }
        }

        // Light and noise, per frame from its own seed so that any frame can be reproduced.
        let l = self.scenario.lighting;
        let mut rng = XorShift(
            (self.scenario.noise.seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15))
                .wrapping_add(0x632B_E59B_D9B4_E019)
                | 1,
        );
        let flick = self.gauss[(rng.next() & 4095) as usize] as f64 * l.flicker;
        let gain = (1.0
            + l.gain_amplitude
                * (2.0 * std::f64::consts::PI * t_ms / 1000.0 / l.gain_period_s.max(1e-6)).sin()
            + flick) as f32;
        let rs = self.scenario.noise.rgb_sigma as f32;
        let ds = self.scenario.noise.depth_sigma_mm as f32;
        let (rgb, depth) = out.split_at_mut(w * h * 3);
        let in_rect =
            |u: usize, v: usize| u >= rect.u0 && u < rect.u1 && v >= rect.v0 && v < rect.v1;
        let mut bits = 0u64;
        let mut left = 0;
        let mut next_idx = |rng: &mut XorShift| {
            if left == 0 {
                bits = rng.next();
                left = 5;
            }
            let i = (bits & 4095) as usize;
            bits >>= 12;
            left -= 1;
            i
        };
        for v in 0..h {
            let row_dyn = v >= rect.v0 && v < rect.v1;
            for u in 0..w {
                let i = v * w + u;
                let c = if row_dyn && in_rect(u, v) {
                    &self.dyn_layer.color[i]
                } else {
                    &self.static_layer.color[i]
                };
                for ch in 0..3 {
                    let x = c[ch] * gain + rs * self.gauss[next_idx(&mut rng)];
                    rgb[3 * i + ch] = x.clamp(0.0, 255.0) as u8;
                }
            }
        }
        if self.scenario.depth {
            let (fly, drop) = (
                self.scenario.noise.depth_flying,
                self.scenario.noise.depth_dropout,
            );
            let surface = |u: usize, v: usize| {
                let i = v * w + u;
                if in_rect(u, v) {
                    self.dyn_layer.depth[i]
                } else {
                    self.static_layer.depth[i]
                }
            };
            for v in 0..h {
                for u in 0..w {
                    let i = v * w + u;
                    let mut z = surface(u, v);
                    // Only a scenario that asks for edge artefacts draws for them, so that
                    // every other keeps its frames to the bit.
                    if fly + drop > 0.0 && z.is_finite() {
                        if let Some(zn) = edge_neighbour(&surface, u, v, w, h, z) {
                            let r = unit(rng.next());
                            if r < fly {
                                z += unit(rng.next()) * (zn - z);
                            } else if r < fly + drop {
                                z = f64::NAN;
                            }
                        }
                    }
                    let mm = if z.is_finite() {
                        (z as f32 + ds * self.gauss[next_idx(&mut rng)])
                            .round()
                            .clamp(1.0, 65535.0) as u16
                    } else {
                        0
                    };
                    depth[2 * i..2 * i + 2].copy_from_slice(&mm.to_le_bytes());
                }
            }
        }
        let stamp = self.start_ns + (k as f64 * 1e9 / self.scenario.fps).round() as u64;
        FrameHeader::packed(
            cam.width,
            cam.height,
            self.scenario.depth,
            k,
            stamp,
            cam.camera_id,
        )
    }
}

fn placement_ms(t: &Timing) -> f64 {
    t.approach_ms + t.dwell_ms + t.retreat_ms + t.still_ms
}

/// The depth of the 4-neighbour of (u, v) whose surface is farthest from `z`, when that is
/// over `EDGE_MM` (a neighbour with no surface, beyond the table, counts as none).
fn edge_neighbour(
    surface: &dyn Fn(usize, usize) -> f64,
    u: usize,
    v: usize,
    w: usize,
    h: usize,
    z: f64,
) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut look = |zn: f64| {
        if zn.is_finite()
            && (zn - z).abs() > scenario::EDGE_MM
            && best.is_none_or(|b| (zn - z).abs() > (b - z).abs())
        {
            best = Some(zn);
        }
    };
    if u > 0 {
        look(surface(u - 1, v));
    }
    if u + 1 < w {
        look(surface(u + 1, v));
    }
    if v > 0 {
        look(surface(u, v - 1));
    }
    if v + 1 < h {
        look(surface(u, v + 1));
    }
    best
}

/// A uniform number in [0, 1) from 53 random bits.
fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

/// xorshift64*: fast and good enough for sensor noise.
struct XorShift(u64);
impl XorShift {
    #[inline]
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

/// What a live run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct PublishReport {
    pub frames: u64,
    /// Frames whose render finished after their deadline.
    pub late: u64,
    pub median_render_ms: f64,
}

/// How long a stepped camera waits for its subscriber to take a frame before it goes on
/// at its own pace.
const LOCKSTEP_WAIT: Duration = Duration::from_secs(2);

/// Publishes the scenario on `teachcell/<camera>/frames`: at `fps` by the wall clock, or
/// when `stepped` (stamps still at the nominal rate) each frame as soon as the subscriber
/// has taken the one before (`frames::transport::CONSUMED`), or as fast as it renders when
/// no subscriber says so. Stops after
/// `max_frames` when given, at the end of the demonstration otherwise (unless repeating), or
/// when `stop` says so.
pub fn publish(
    mut sim: CamSim,
    camera: &str,
    stepped: bool,
    max_frames: Option<u64>,
    stop: &dyn Fn() -> bool,
) -> Result<PublishReport, TransportError> {
    let publisher = FramePublisher::open(camera, sim.payload_len())?;
    let fps = sim.scenario().fps;
    let start = Instant::now();
    if !stepped {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        sim.set_start_ns(now);
    }
    let mut report = PublishReport::default();
    let mut times = Vec::new();
    // A stepped camera starts in lock-step: its subscriber is usually there first.
    let mut lockstep = stepped;
    while sim.has_next() && max_frames.is_none_or(|m| report.frames < m) && !stop() {
        let k = sim.frame_index();
        let due = start + Duration::from_secs_f64(k as f64 / fps);
        if !stepped {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let t0 = Instant::now();
        let len = sim.payload_len();
        publisher.publish(len, |buf| sim.render_next(buf))?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if stepped {
            // Lock-step with a subscriber that says it has taken each frame; one that stops
            // saying so (gone, or not ours) gets frames at render speed until it does again.
            lockstep = publisher.wait_consumed(if lockstep {
                LOCKSTEP_WAIT
            } else {
                Duration::ZERO
            });
        }
        if !stepped && Instant::now() > due + Duration::from_secs_f64(1.0 / fps) {
            report.late += 1;
        }
        report.frames += 1;
    }
    times.sort_by(f64::total_cmp);
    report.median_render_ms = times.get(times.len() / 2).copied().unwrap_or(0.0);
    Ok(report)
}
