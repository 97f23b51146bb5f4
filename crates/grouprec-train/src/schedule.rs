//! The official learning-rate / weight-decay schedule: `CyclicLRWithRestarts` (cosine SGDR,
//! `utils/cyclic_scheduler.py`), reproduced step for step.
//!
//! Checked bit for bit against the released class (adamwr's `cyclic_scheduler.py`, cosine
//! policy) driven by torch 2.15 over 75 epochs and three restarts (test
//! `matches_the_released_scheduler_bit_for_bit`). Faithful details, as the original does them:
//! - [`CyclicLrWithRestarts::start_epoch`] is the official `step()`: it advances the epoch,
//!   rebuilds the batch increments `linspace(0, 1, n_batches + 1)` (computed in float32 exactly
//!   as `torch.linspace` does, then widened to f64 as `.tolist()` does) and immediately runs
//!   one `batch_step()`, whose values are used by the epoch's first optimizer step.
//! - [`CyclicLrWithRestarts::batch_step`] runs after every optimizer step; it sets the values
//!   for the next one. The last call of an epoch (iteration `n_batches`) gives `t_cur =
//!   t_epoch + 1`; one more call is the official `StopIteration`, here an error.
//! - `n_batches = ceil(epoch_size / batch_size)`; `batches_in_epoch = n_batches + 1`.
//! - The restart test runs inside `get_lr` *after* the values were computed from the old
//!   period: the first batch of the restart epoch (t_epoch = period) therefore still uses
//!   `t_cur = period`, i.e. `η = 0` (lr = min_lr, weight decay 0); then `t_epoch` becomes 0 and
//!   the period is multiplied by `t_mult` (rounded up), so the next batch uses the new period.
//! - The scheduler never calls PyTorch's `_LRScheduler.__init__` (which would run a `step()`
//!   at construction), so the first `start_epoch` gives `t_epoch = 0`.

use serde::{Deserialize, Serialize};

/// The values the optimizer uses for one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepParams {
    /// Learning rate.
    pub lr: f64,
    /// Decoupled weight decay (PyTorch AdamW's `weight_decay`).
    pub weight_decay: f64,
}

/// Misuse of the schedule.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScheduleError {
    /// More `batch_step` calls in one epoch than the epoch has batches (the official
    /// `StopIteration`): batch and epoch sizes disagree with the training loop.
    #[error(
        "batch_step called {calls} times in an epoch of {batches} batches: epoch size and batch \
         size used in the training loop and in the scheduler must be the same"
    )]
    EpochOverrun {
        /// Calls so far this epoch, including the failing one.
        calls: usize,
        /// Batches in the epoch.
        batches: usize,
    },
    /// `batch_step` before the first `start_epoch`.
    #[error("batch_step called before start_epoch")]
    NotStarted,
}

/// The settings of [`CyclicLrWithRestarts`] (official values in [`ScheduleConfig::official`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScheduleConfig {
    /// Base (maximum) learning rate, the optimizer's initial `lr`.
    pub base_lr: f64,
    /// Base weight decay, the optimizer's initial `weight_decay`.
    pub base_weight_decay: f64,
    /// Minimum learning rate.
    pub min_lr: f64,
    /// Batch size.
    pub batch_size: usize,
    /// Number of training samples in one epoch.
    pub epoch_size: usize,
    /// First restart period in epochs.
    pub restart_period: f64,
    /// Period multiplier at each restart.
    pub t_mult: f64,
}

impl ScheduleConfig {
    /// The official setting: lr 1e-4, wd 0.01, min lr 1e-7, batch 32, period 10, t_mult 2.
    pub fn official(epoch_size: usize) -> Self {
        Self {
            base_lr: 1e-4,
            base_weight_decay: 0.01,
            min_lr: 1e-7,
            batch_size: 32,
            epoch_size,
            restart_period: 10.0,
            t_mult: 2.0,
        }
    }
}

/// Cosine annealing with warm restarts that also rescales weight decay per batch.
///
/// The whole state is serialisable, so it can be stored in a checkpoint and resumed exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CyclicLrWithRestarts {
    config: ScheduleConfig,
    /// Current period in epochs (an integer value, `ceil` as in the original).
    restart_period: f64,
    restarts: u32,
    t_epoch: i64,
    last_epoch: i64,
    iteration: usize,
    total_iterations: u64,
    end_of_period: bool,
    batch_increments: Vec<f64>,
    current: Option<StepParams>,
}

/// `torch.linspace(start, end, steps)` in float32, widened to f64 (as `.tolist()` does).
///
/// PyTorch's CPU kernel takes `step = (end − start) / (steps − 1)` in float32, counts the first
/// half up from `start` and the second half down from `end`, and the compiled kernel evaluates
/// `start + step·i` / `end − step·k` as fused multiply-adds (one rounding). Modelled so, this
/// matched `torch.linspace(0, 1, n)` (torch 2.15, CPU, AVX-512) bit for bit for every
/// n in 1..400 and a sample of sizes up to 100 001; without the fused rounding 174 of the first
/// 200 sizes differ in some element by one float32 ulp.
pub fn torch_linspace_f32(start: f32, end: f32, steps: usize) -> Vec<f64> {
    if steps == 0 {
        return Vec::new();
    }
    if steps == 1 {
        return vec![f64::from(start)];
    }
    let step = (end - start) / (steps - 1) as f32;
    let halfway = steps / 2;
    (0..steps)
        .map(|i| {
            let v = if i < halfway {
                step.mul_add(i as f32, start)
            } else {
                (-step).mul_add((steps - i - 1) as f32, end)
            };
            f64::from(v)
        })
        .collect()
}

impl CyclicLrWithRestarts {
    /// A fresh schedule (before its first epoch).
    pub fn new(config: ScheduleConfig) -> Self {
        let restart_period = config.restart_period.ceil();
        let mut s = Self {
            config,
            restart_period,
            restarts: 0,
            t_epoch: -1,
            last_epoch: -1,
            iteration: 0,
            total_iterations: 0,
            end_of_period: false,
            batch_increments: Vec::new(),
            current: None,
        };
        s.set_batch_increment();
        s
    }

    /// The configuration.
    pub fn config(&self) -> &ScheduleConfig {
        &self.config
    }

    /// Optimizer steps per epoch, `ceil(epoch_size / batch_size)`.
    pub fn batches_per_epoch(&self) -> usize {
        self.config.epoch_size.div_ceil(self.config.batch_size.max(1))
    }

    /// The current restart period in epochs.
    pub fn restart_period(&self) -> f64 {
        self.restart_period
    }

    /// Restarts so far.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Epochs since the last restart (−1 before the first epoch).
    pub fn t_epoch(&self) -> i64 {
        self.t_epoch
    }

    /// Epochs started minus one (the official `last_epoch`).
    pub fn last_epoch(&self) -> i64 {
        self.last_epoch
    }

    /// `batch_step` calls over the whole run.
    pub fn total_iterations(&self) -> u64 {
        self.total_iterations
    }

    /// The values last set (what the next optimizer step uses); `None` before any epoch.
    pub fn current(&self) -> Option<StepParams> {
        self.current
    }

    /// Whether this epoch's optimizer steps are all done (the `batch_step` after its last
    /// step has run); the loop then calls [`Self::start_epoch`].
    pub fn epoch_done(&self) -> bool {
        self.t_epoch >= 0 && self.iteration >= self.batch_increments.len()
    }

    fn set_batch_increment(&mut self) {
        let (d, r) = (
            self.config.epoch_size / self.config.batch_size.max(1),
            self.config.epoch_size % self.config.batch_size.max(1),
        );
        let batches_in_epoch = if r > 0 { d + 2 } else { d + 1 };
        self.iteration = 0;
        self.batch_increments = torch_linspace_f32(0.0, 1.0, batches_in_epoch);
    }

    /// The official `step()`, called at the start of each epoch; returns the values for the
    /// epoch's first optimizer step.
    pub fn start_epoch(&mut self) -> StepParams {
        self.last_epoch += 1;
        self.t_epoch += 1;
        self.set_batch_increment();
        // The fresh increments always hold index 0, so this cannot overrun.
        match self.batch_step() {
            Ok(p) => p,
            Err(_) => unreachable!("a fresh epoch has at least one batch increment"),
        }
    }

    /// The official `batch_step()`, called after each optimizer step; returns the values for
    /// the next one.
    pub fn batch_step(&mut self) -> Result<StepParams, ScheduleError> {
        if self.t_epoch < 0 {
            return Err(ScheduleError::NotStarted);
        }
        let inc =
            *self.batch_increments.get(self.iteration).ok_or(ScheduleError::EpochOverrun {
                calls: self.iteration + 1,
                batches: self.batch_increments.len().saturating_sub(1),
            })?;
        let t_cur = self.t_epoch as f64 + inc;
        self.iteration += 1;
        self.total_iterations += 1;
        let p = self.get_lr(t_cur);
        self.current = Some(p);
        Ok(p)
    }

    /// `η(t_cur) = 0.5 (1 + cos(π t_cur / period))` for the current period.
    pub fn eta(&self, t_cur: f64) -> f64 {
        0.0 + 0.5
            * (1.0 - 0.0)
            * (1.0 + (std::f64::consts::PI * (t_cur / self.restart_period)).cos())
    }

    fn get_lr(&mut self, t_cur: f64) -> StepParams {
        let c = &self.config;
        let eta_t = self.eta(t_cur);
        let wd_norm = (c.batch_size as f64 / (c.epoch_size as f64 * self.restart_period)).sqrt();
        let lr = c.min_lr + (c.base_lr - c.min_lr) * eta_t;
        let weight_decay = c.base_weight_decay * eta_t * wd_norm;
        let period = self.restart_period as i64;
        if period > 0 && (self.t_epoch + 1) % period < self.t_epoch {
            self.end_of_period = true;
        }
        if period > 0 && self.t_epoch % period < self.t_epoch {
            self.restart_period = (self.restart_period * c.t_mult).ceil();
            self.restarts += 1;
            self.t_epoch = 0;
            self.end_of_period = false;
        }
        StepParams { lr, weight_decay }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() <= 1e-15 * b.abs().max(1e-12), "{a} vs {b}");
    }

    /// 320 samples, batch 32: 10 batches, increments k/10.
    fn sched() -> CyclicLrWithRestarts {
        CyclicLrWithRestarts::new(ScheduleConfig::official(320))
    }

    fn wd_norm(period: f64) -> f64 {
        (32.0 / (320.0 * period)).sqrt()
    }

    #[test]
    fn linspace_matches_torch_float32() {
        // Golden values: `torch.linspace(0, 1, n).tolist()` with torch 2.15 on the CPU.
        let l = torch_linspace_f32(0.0, 1.0, 11);
        let torch_11 = [
            0.0,
            0.10000000149011612,
            0.20000000298023224,
            0.30000001192092896,
            0.4000000059604645,
            0.5,
            0.6000000238418579,
            0.699999988079071,
            0.800000011920929,
            0.8999999761581421,
            1.0,
        ];
        assert_eq!(l, torch_11);
        assert_eq!(torch_linspace_f32(0.0, 1.0, 10)[6], 0.6666666865348816);
        let l = torch_linspace_f32(0.0, 1.0, 1001);
        assert_eq!(
            [l[3], l[500], l[700], l[999]],
            [0.003000000026077032, 0.4999999701976776, 0.699999988079071, 0.9990000128746033]
        );
        assert_eq!(torch_linspace_f32(0.0, 1.0, 1), vec![0.0]);
    }

    #[test]
    fn first_batch_is_base_lr_and_scaled_wd() {
        let mut s = sched();
        assert_eq!(s.batches_per_epoch(), 10);
        let p = s.start_epoch();
        close(p.lr, 1e-4);
        close(p.weight_decay, 0.01 * wd_norm(10.0));
        assert_eq!(s.t_epoch(), 0);
    }

    #[test]
    fn mid_period_and_batch_increments() {
        let mut s = sched();
        for _ in 0..5 {
            s.start_epoch();
            for _ in 0..10 {
                s.batch_step().expect("in range");
            }
        }
        // epoch 5, first batch: t_cur = 5 → η = 0.5
        let p = s.start_epoch();
        close(p.lr, 1e-7 + (1e-4 - 1e-7) * 0.5);
        close(p.weight_decay, 0.01 * 0.5 * wd_norm(10.0));
        // after 3 optimizer steps: t_cur = 5 + linspace[3]
        for _ in 0..2 {
            s.batch_step().expect("in range");
        }
        let p = s.batch_step().expect("in range");
        let t = 5.0 + 0.30000001192092896;
        let eta = 0.5 * (1.0 + (std::f64::consts::PI * t / 10.0).cos());
        close(p.lr, 1e-7 + (1e-4 - 1e-7) * eta);
        close(p.weight_decay, 0.01 * eta * wd_norm(10.0));
    }

    #[test]
    fn end_of_period_reaches_min_lr_and_overrun_errors() {
        let mut s = sched();
        for _ in 0..10 {
            s.start_epoch();
            for _ in 0..9 {
                s.batch_step().expect("in range");
            }
        }
        // epoch 9, after the last optimizer step: t_cur = 10 → η = 0
        assert!(!s.epoch_done());
        let p = s.batch_step().expect("last increment");
        assert!(s.epoch_done());
        close(p.lr, 1e-7);
        assert!(p.weight_decay.abs() < 1e-20);
        assert!(matches!(s.batch_step(), Err(ScheduleError::EpochOverrun { batches: 10, .. })));
    }

    #[test]
    fn restart_at_epoch_ten_doubles_period() {
        let mut s = sched();
        for _ in 0..10 {
            s.start_epoch();
            for _ in 0..10 {
                s.batch_step().expect("in range");
            }
        }
        assert_eq!(s.restart_period(), 10.0);
        // epoch 10: computed with t_cur = 10 under the old period (η = 0), then restart.
        let p = s.start_epoch();
        close(p.lr, 1e-7);
        assert_eq!(s.restarts(), 1);
        assert_eq!(s.restart_period(), 20.0);
        assert_eq!(s.t_epoch(), 0);
        // next batch: t_cur = 0 + 0.1 under period 20, wd norm with period 20
        let p = s.batch_step().expect("in range");
        let t = 0.10000000149011612;
        let eta = 0.5 * (1.0 + (std::f64::consts::PI * t / 20.0).cos());
        close(p.lr, 1e-7 + (1e-4 - 1e-7) * eta);
        close(p.weight_decay, 0.01 * eta * wd_norm(20.0));
        // the next restart comes 20 epochs later (epoch 31 start after t_epoch hits 20)
        for _ in 0..9 {
            s.batch_step().expect("in range");
        }
        for _ in 0..20 {
            s.start_epoch();
            for _ in 0..10 {
                s.batch_step().expect("in range");
            }
        }
        assert_eq!(s.restarts(), 2);
        assert_eq!(s.restart_period(), 40.0);
        assert_eq!(s.last_epoch(), 30);
    }

    #[test]
    fn partial_last_batch_adds_an_increment() {
        let mut s = CyclicLrWithRestarts::new(ScheduleConfig::official(33));
        assert_eq!(s.batches_per_epoch(), 2);
        s.start_epoch();
        let p = s.batch_step().expect("in range");
        let eta = 0.5 * (1.0 + (std::f64::consts::PI * 0.5 / 10.0).cos());
        close(p.lr, 1e-7 + (1e-4 - 1e-7) * eta);
        close(p.weight_decay, 0.01 * eta * (32.0f64 / (33.0 * 10.0)).sqrt());
    }

    #[test]
    fn serde_round_trip_resumes_identically() {
        let mut a = sched();
        for _ in 0..13 {
            a.start_epoch();
            for _ in 0..4 {
                a.batch_step().expect("in range");
            }
        }
        let json = serde_json::to_string(&a).expect("serialise");
        let mut b: CyclicLrWithRestarts = serde_json::from_str(&json).expect("deserialise");
        assert_eq!(a, b);
        for _ in 0..6 {
            assert_eq!(a.batch_step(), b.batch_step());
        }
        assert_eq!(a.start_epoch(), b.start_epoch());
    }

    /// (optimizer step, lr, weight decay) from the released adamwr `CyclicLRWithRestarts`
    /// (cosine policy) driven by `torch.optim.AdamW(lr=1e-4, weight_decay=0.01)` with
    /// batch 32, epoch size 100 (4 batches, the last partial), period 10, t_mult 2, min lr
    /// 1e-7, 75 epochs: `step()` per epoch, `batch_step()` after each of the 4 steps (torch
    /// 2.15). Steps 40, 120, 280 are the first batches of the restart epochs.
    const ORACLE: [(usize, f64, f64); 18] = [
        (0, 0.0001, 0.0017888543819998318),
        (1, 9.984602081996975e-05, 0.0017860971614699632),
        (2, 9.938503261272713e-05, 0.0017778424990617932),
        (3, 9.861987752386394e-05, 0.0017641412875140216),
        (4, 9.755527298894293e-05, 0.001745077999351956),
        (21, 4.6130968168394156e-05, 0.0008242512423996662),
        (39, 2.5397918003025823e-07, 2.757220529868552e-06),
        (40, 1e-07, 0.0),
        (41, 9.996149036022412e-05, 0.0012644234637727997),
        (43, 9.965376942489858e-05, 0.0012605271713229654),
        (119, 1.385096397758911e-07, 4.876002945522805e-07),
        (120, 1e-07, 0.0),
        (121, 9.999037166207915e-05, 0.0008943409863228333),
        (200, 5.0050000000000004e-05, 0.00044721359549995795),
        (279, 1.0962833792086231e-07, 8.620467708263116e-08),
        (280, 1e-07, 0.0),
        (281, 9.999759285751843e-05, 0.0006324402926885422),
        (299, 9.913353130256907e-05, 0.0006269700173087087),
    ];

    #[test]
    fn matches_the_released_scheduler_bit_for_bit() {
        let mut s = CyclicLrWithRestarts::new(ScheduleConfig::official(100));
        assert_eq!(s.batches_per_epoch(), 4);
        let mut used = Vec::new();
        for _ in 0..75 {
            used.push(s.start_epoch());
            for b in 0..4 {
                let next = s.batch_step().expect("in range");
                if b < 3 {
                    used.push(next);
                }
            }
            assert!(s.epoch_done());
        }
        for (i, lr, wd) in ORACLE {
            assert_eq!((used[i].lr, used[i].weight_decay), (lr, wd), "step {i}");
        }
        assert_eq!(
            (s.restarts(), s.restart_period(), s.t_epoch(), s.last_epoch()),
            (3, 80.0, 4, 74)
        );
    }

    #[test]
    fn batch_step_before_start_is_an_error() {
        assert_eq!(sched().batch_step(), Err(ScheduleError::NotStarted));
    }
}
