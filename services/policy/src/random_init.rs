//! The normalizer statistics a policy with `weights = "random"` runs on. A random network's
//! outputs fill [-1, 1] with a bias that depends on the seed (measured for the tiny preset: per
//! dimension up to ±0.4 of the range, sd 0.6), so the identity map would ask for metre steps and
//! a plain min-max map of the step limits would walk the arm out of the workspace within seconds.
//! Instead, as a trained checkpoint's statistics come from demonstrations, these come from the
//! deployment: translation and rotation per action are small enough that even a network pushing
//! one way at its full range stays inside `[servo]`'s workspace box for [`WANDER_S`] from
//! `[world] home_tcp_m` (and its tool inside `servo.max_tilt_rad`), and never above
//! `servo.max_step_m` / `max_step_rad`; the gripper spans
//! its range; proprioception maps the workspace box, full-turn Euler angles and the gripper
//! range to [-1, 1]. A checkpoint keeps its own statistics.

use std::collections::HashMap;

use candle_core::{DType, Device, Result, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder};
use rt_config::Config;

use flowrt_infer::proprio::PROPRIO_DIM;
use flowrt_runtime::msg::ACTION_DIM;

/// How long a random policy biased fully one way takes at least to reach the workspace's edge.
pub const WANDER_S: f64 = 60.0;
/// Share of a limit (step size, gripper range) the outputs may use: room for f32 rounding.
const MARGIN: f64 = 0.9;
/// The narrowest range per dimension, just over the normalizer's 1e-4 below which it treats a
/// dimension as constant; half of it is still under the smallest allowed step limit's share.
const MIN_RANGE: f64 = 1.01e-4;

/// `[min, max]` per dimension of the action and the proprioception normalizers.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub action: ([f64; ACTION_DIM], [f64; ACTION_DIM]),
    pub proprio: ([f64; PROPRIO_DIM], [f64; PROPRIO_DIM]),
}

impl Stats {
    /// From the deployment's limits.
    pub fn from_config(cfg: &Config) -> Self {
        let s = &cfg.servo;
        let home = cfg.world.home_tcp_m;
        let room_m = (0..3)
            .map(|i| (home[i] - s.workspace_min_m[i]).min(s.workspace_max_m[i] - home[i]))
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        let actions = WANDER_S / cfg.cadence.action_dt_ms * 1e3;
        // Per axis: a step of a at most on every axis is sqrt(3) a long.
        let max_axis_m = MARGIN * s.max_step_m / 3f64.sqrt();
        let axis_m = (room_m / actions).min(max_axis_m);
        // Rotation uses the same share of its own limit, and stays inside the tilt cone as long.
        let axis_rad = (MARGIN * s.max_step_rad / 3f64.sqrt() * (axis_m / max_axis_m))
            .min(MARGIN * s.max_tilt_rad / actions / 3f64.sqrt());
        let half = |v: f64| (v.max(MIN_RANGE / 2.0), v.max(MIN_RANGE / 2.0));
        let ((t_lo, t_hi), (r_lo, r_hi)) = (half(axis_m), half(axis_rad));
        let inset = (1.0 - MARGIN) / 2.0 * (s.gripper_max_m - s.gripper_min_m);
        let (g_lo, g_hi) = (s.gripper_min_m + inset, s.gripper_max_m - inset);
        let pi = std::f64::consts::PI;
        let (w_lo, w_hi) = (s.workspace_min_m, s.workspace_max_m);
        Self {
            action: (
                [-t_lo, -t_lo, -t_lo, -r_lo, -r_lo, -r_lo, g_lo],
                [t_hi, t_hi, t_hi, r_hi, r_hi, r_hi, g_hi],
            ),
            proprio: (
                [w_lo[0], w_lo[1], w_lo[2], -pi, -pi, -pi, s.gripper_min_m],
                [w_hi[0], w_hi[1], w_hi[2], pi, pi, pi, s.gripper_max_m],
            ),
        }
    }

    /// `vb` with these statistics under the policy's `normalizer.{action,proprio}.{min,max}`.
    pub fn over<'a>(&self, vb: VarBuilder<'a>) -> Result<VarBuilder<'a>> {
        let dev = vb.device().clone();
        let t = |v: &[f64]| Tensor::new(v, &dev)?.to_dtype(DType::F32);
        let tensors = HashMap::from([
            ("normalizer.action.min".to_owned(), t(&self.action.0)?),
            ("normalizer.action.max".to_owned(), t(&self.action.1)?),
            ("normalizer.proprio.min".to_owned(), t(&self.proprio.0)?),
            ("normalizer.proprio.max".to_owned(), t(&self.proprio.1)?),
        ]);
        let dtype = vb.dtype();
        let backend = Overlay { tensors, rest: vb };
        Ok(VarBuilder::from_backend(Box::new(backend), dtype, dev))
    }
}

/// Named tensors over another builder, which gives every other name.
struct Overlay<'a> {
    tensors: HashMap<String, Tensor>,
    rest: VarBuilder<'a>,
}

impl SimpleBackend for Overlay<'_> {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, _: &Device) -> Result<Tensor> {
        match self.tensors.get(name) {
            Some(t) if t.shape() == &s => t.to_dtype(dtype),
            Some(t) => candle_core::bail!(
                "`{name}` is {:?} for the random initialisation but the model asks for {s:?}",
                t.shape()
            ),
            None => self.rest.get_with_hints_dtype(s, name, h, dtype),
        }
    }

    fn get_unchecked(&self, name: &str, dtype: DType, _: &Device) -> Result<Tensor> {
        match self.tensors.get(name) {
            Some(t) => t.to_dtype(dtype),
            None => self.rest.get_unchecked_dtype(name, dtype),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.tensors.contains_key(name) || self.rest.contains_tensor(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_models::normalizer::MinMax;
    use flowrt_models::weights;
    use flowrt_runtime::motion::TcpPose;
    use flowrt_runtime::msg::{ActionChunk, CONTRACT_VERSION};
    use flowrt_runtime::schedule::{
        ChunkOrder, Now, Plan, ScheduleConfig, StateHistory, plan_chunk,
    };

    /// The action map of the default deployment, as the policy builds it.
    fn action_map(cfg: &Config) -> MinMax {
        let vb = Stats::from_config(cfg)
            .over(weights::seeded(0, DType::F32, &Device::Cpu))
            .unwrap();
        MinMax::new(ACTION_DIM, vb.pp("normalizer").pp("action")).unwrap()
    }

    /// A chunk of `rows` (in the network's [-1, 1]) through `map`, checked by the servo's own
    /// validation from the home pose.
    fn servo_check(
        cfg: &Config,
        map: &MinMax,
        rows: &[[f32; ACTION_DIM]],
    ) -> std::result::Result<(), String> {
        let sc = ScheduleConfig::from_config(cfg);
        let raw = map
            .unnormalize(
                &Tensor::new(
                    rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
                    &Device::Cpu,
                )
                .unwrap(),
            )
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let mut chunk = ActionChunk {
            contract: CONTRACT_VERSION,
            chunk_id: 1,
            t_obs_ns: 1_000_000_000,
            dt_ns: sc.action_dt_ns,
            ..ActionChunk::default()
        };
        for r in &raw {
            chunk
                .push(std::array::from_fn(|k| f64::from(r[k])))
                .unwrap();
        }
        let mut history = StateHistory::new(8, sc.period_ns);
        let (p, r) = (cfg.world.home_tcp_m, cfg.world.home_rotation_vector_rad);
        let pose = [p[0], p[1], p[2], r[0], r[1], r[2]];
        history.push(chunk.t_obs_ns, TcpPose::from_ur(pose).into());
        plan_chunk(
            &chunk,
            &history,
            Now::full_speed(chunk.t_obs_ns),
            &ChunkOrder::default(),
            &[0.0; 6],
            &sc,
            &mut Plan::default(),
        )
        .map_err(|e| e.to_string())
    }

    #[test]
    fn the_extremes_of_the_network_range_pass_the_servo_for_the_wander_time() {
        let cfg = Config::default();
        let map = action_map(&cfg);
        // Every corner of [-1, 1]^7 is one action the servo must accept.
        for corner in 0..1u32 << ACTION_DIM {
            let row = std::array::from_fn(|k| if corner >> k & 1 == 1 { 1.0 } else { -1.0 });
            let chunk = vec![row; cfg.cadence.h_a as usize];
            servo_check(&cfg, &map, &chunk).unwrap_or_else(|e| panic!("corner {row:?}: {e}"));
        }
        // A network stuck at either end on every axis for WANDER_S worth of actions stays inside.
        let stats = Stats::from_config(&cfg);
        let steps = WANDER_S / cfg.cadence.action_dt_ms * 1e3;
        for i in 0..3 {
            let end = cfg.world.home_tcp_m[i] + steps * stats.action.1[i];
            assert!(
                end <= cfg.servo.workspace_max_m[i],
                "axis {i} ends at {end}"
            );
            let end = cfg.world.home_tcp_m[i] + steps * stats.action.0[i];
            assert!(
                end >= cfg.servo.workspace_min_m[i],
                "axis {i} ends at {end}"
            );
        }
        // The check is live: past the margin the gripper leaves its range.
        let wide = vec![[1.0 / MARGIN as f32 + 0.01; ACTION_DIM]; cfg.cadence.h_a as usize];
        let err = servo_check(&cfg, &map, &wide).unwrap_err();
        assert!(err.contains("GripperOutOfRange"), "{err}");
    }

    #[test]
    fn tighter_limits_give_smaller_steps() {
        let mut cfg = Config::default();
        let wide = Stats::from_config(&cfg);
        cfg.servo.max_step_m = 3e-4;
        cfg.servo.max_step_rad = 1e-3;
        let tight = Stats::from_config(&cfg);
        assert!(tight.action.1[0] < wide.action.1[0] && tight.action.1[3] < wide.action.1[3]);
        let map = action_map(&cfg);
        let chunk: Vec<_> = (0..cfg.cadence.h_a)
            .map(|k| [if k % 2 == 0 { 1.0 } else { -1.0 }; ACTION_DIM])
            .collect();
        servo_check(&cfg, &map, &chunk).unwrap();
    }
}
