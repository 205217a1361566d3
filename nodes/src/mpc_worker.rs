//! Real-time solves of the MPC law off the loop (issue 8): the law's heavy half
//! ([`MpcSolver`]) runs on a worker thread; the controller node answers every loop sample at
//! once from the newest plan plus its first-stage feedback ([`MpcLaw`], detached), and only
//! moves requests and plans between the two, never waiting: bounded channels, `try_send` /
//! `try_recv`, no allocation per sample. Lockstep runs do not use it (the solve stays inside
//! its sample, deterministic: lockstep == offline).

use pendubot_core::laws::mpc::{MpcLaw, MpcPlan, SolveRequest};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;
use tracing::warn;

pub struct MpcWorker {
    requests: Option<SyncSender<SolveRequest>>,
    plans: Option<Receiver<MpcPlan>>,
    /// A request the worker could not take yet (it is busy and one is queued): the newest wins.
    unsent: Option<SolveRequest>,
    handle: Option<JoinHandle<()>>,
    /// Plans handed to the law.
    pub plans_taken: u64,
}

impl MpcWorker {
    /// Detaches `law`'s solver and runs it on a thread `{name}-mpc`; `None` if the law was
    /// already detached.
    pub fn start(law: &mut MpcLaw, name: &str) -> anyhow::Result<Option<Self>> {
        let Some(mut solver) = law.detach() else {
            return Ok(None);
        };
        let (req_tx, req_rx) = sync_channel::<SolveRequest>(1);
        let (plan_tx, plan_rx) = sync_channel::<MpcPlan>(4);
        let handle = std::thread::Builder::new()
            .name(format!("{name}-mpc"))
            .spawn(move || {
                while let Ok(r) = req_rx.recv() {
                    // Feedback phase, plan out, then the preparation of the next problem while
                    // the loop already uses the plan (RTI).
                    let plan = solver.solve(&r);
                    if plan_tx.send(plan).is_err() {
                        break;
                    }
                    solver.prepare();
                }
            })
            .map_err(|e| anyhow::anyhow!("{name}: cannot start the MPC worker thread: {e}"))?;
        Ok(Some(Self {
            requests: Some(req_tx),
            plans: Some(plan_rx),
            unsent: None,
            handle: Some(handle),
            plans_taken: 0,
        }))
    }

    /// Before a sample of the law: the plans that are back.
    pub fn collect(&mut self, law: &mut MpcLaw) {
        if let Some(rx) = self.plans.as_ref() {
            while let Ok(p) = rx.try_recv() {
                if law.offer_plan(p) {
                    self.plans_taken += 1;
                }
            }
        }
    }

    /// After a sample of the law: its request, if it left one, to the worker.
    pub fn dispatch(&mut self, law: &mut MpcLaw) {
        if let Some(r) = law.take_request() {
            self.unsent = Some(r);
        }
        let Some(r) = self.unsent.take() else { return };
        let Some(tx) = self.requests.as_ref() else {
            return;
        };
        match tx.try_send(r) {
            Ok(()) => {}
            Err(TrySendError::Full(r)) => self.unsent = Some(r),
            Err(TrySendError::Disconnected(_)) => {
                warn!("the MPC worker thread has stopped: the law keeps its last plan");
                self.requests = None;
            }
        }
    }
}

impl Drop for MpcWorker {
    fn drop(&mut self) {
        // Closing both channels ends the worker's loop (at its next receive or send).
        self.requests = None;
        self.plans = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
