//! The hybrid sampled-data loop: a [`SteppedPlant`] integrated between events with the torque
//! held, a camera sensor, encoders and a supervised [`Controller`].
//!
//! Events are the controller ticks t_k = round(k 1e9 / rate_c), the camera exposures
//! e_j = round(j 1e9 / rate_v) and the frame deliveries e_j + L, in integer nanoseconds. At an event time: exposure, delivery, tick,
//! latch tau (docs/architecture.md, "Order at an event time t"). Output rows at an event time
//! are taken after its events; rows between events come from the plant's dense output.

use crate::arm::Arm;
use crate::blocks::{Controller, FrameIn, SteppedPlant};
use crate::projection::Camera;
use crate::error::Divergence;
use crate::integrate::Stopped;
use crate::sensors::{CameraSensor, Encoders, Frame};
use crate::supervisor::Supervised;
use nalgebra::Vector2;

/// Grid times this close to an event time [s] count as at the event (f64 grid vs ns schedule).
const SNAP: f64 = 1e-10;

pub struct HybridLoop<P, C> {
    pub plant: P,
    /// the exact camera (1)-(2) and the arm's kinematics: what the sensor sees
    pub camera: Camera,
    pub kinematics: Arm,
    pub sensor: CameraSensor,
    pub encoders: Encoders,
    pub ctrl: Supervised<C>,
    /// controller rate [Hz]
    pub rate_c: f64,
    /// every exposure of the run
    pub frames: Vec<Frame>,
    pub ticks: u64,
}

/// What the loop hands the recorder for one output row.
pub struct Row<'a, C> {
    pub t: f64,
    pub q: Vector2<f64>,
    pub qdot: Vector2<f64>,
    pub tau: Vector2<f64>,
    pub ctrl: &'a Supervised<C>,
}

impl<P: SteppedPlant, C: Controller> HybridLoop<P, C> {
    /// Runs to `t_end` [ns], recording rows at `grid` [s] and calling `progress(t)` every
    /// 1000 ticks (false stops the run: `Interrupted`).
    pub fn run(
        &mut self,
        t_end: u64,
        grid: &[f64],
        record: &mut dyn FnMut(&Row<C>),
        progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), Stopped> {
        let (mut k, mut j) = (0u64, 0u64);
        let (mut next_tick, mut next_exp) = (0u64, 0u64);
        let mut t = 0u64;
        let mut tau = Vector2::zeros();
        let mut pending: Option<Frame> = None;
        let mut next_out = 0usize;
        // reserved up front by the caller when it can be (simulate); else grown as needed
        let _ = self.frames.try_reserve((t_end as f64 / 1e9 * self.sensor.rate) as usize + 2);
        loop {
            let (q, qdot) = self.plant.q_qdot();
            // 1. exposure
            if t == next_exp {
                let (cam, kin) = (&self.camera, &self.kinematics);
                let y_c = self.plant.image(t as f64 / 1e9, &q).unwrap_or_else(|| cam.project(&kin.forward_kinematics(&q)));
                let f = self.sensor.expose(t, &y_c, &self.encoders.latch(&q));
                self.frames.push(f);
                j += 1;
                next_exp = self.sensor.exposure_time(j);
            }
            // 2. delivery
            if let Some(f) = self.sensor.deliver(t) {
                pending = Some(f);
            }
            // 3. tick
            if t == next_tick {
                let (qm, qdm) = self.encoders.read(&q, &qdot);
                let fr = pending.as_ref().map(|f| FrameIn { y_c: f.y_c_meas, t_exposure: f.t_exposure as f64 / 1e9, q_exposure: f.q_exposure });
                tau = self.ctrl.step_frame(t, &qm, &qdm, fr.as_ref());
                pending = None;
                k += 1;
                next_tick = crate::config::schedule_ns(k, self.rate_c);
                self.ticks += 1;
                if self.ticks % 100 == 0 && !progress(t as f64 / 1e9) {
                    return Err(self.stopped(Divergence::Interrupted, t));
                }
            }
            // rows at t, after its events
            let ts = t as f64 / 1e9;
            while next_out < grid.len() && grid[next_out] <= ts + SNAP {
                record(&Row { t: grid[next_out], q, qdot, tau, ctrl: &self.ctrl });
                next_out += 1;
            }
            if t >= t_end {
                progress(t as f64 / 1e9);
                return Ok(());
            }
            let mut t_next = next_tick.min(next_exp).min(t_end);
            if let Some(d) = self.sensor.next_delivery() {
                t_next = t_next.min(d);
            }
            // 4. the plant with tau held, rows strictly inside the segment by dense output
            let t1 = t_next as f64 / 1e9;
            // a forward scan, not a binary search of the rest of the grid: a segment holds few rows
            let mut n_inside = next_out;
            while n_inside < grid.len() && grid[n_inside] < t1 - SNAP {
                n_inside += 1;
            }
            let ctrl = &self.ctrl;
            let mut obs = |_k: usize, tr: f64, q: &Vector2<f64>, qdot: &Vector2<f64>| {
                record(&Row { t: tr, q: *q, qdot: *qdot, tau, ctrl });
            };
            self.plant.advance(t1, &tau, &grid[..n_inside], &mut next_out, &mut obs, progress)?;
            t = t_next;
        }
    }

    fn stopped(&self, reason: Divergence, t: u64) -> Stopped {
        Stopped { reason, t: t as f64 / 1e9, stats: Default::default() }
    }
}
