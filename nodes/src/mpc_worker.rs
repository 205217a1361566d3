//! Real-time solves of the MPC law off the loop (issue 8): the law's heavy half
//! ([`MpcSolver`]) runs on a worker thread; the controller node answers every loop sample at
//! once from the newest plan plus its first-stage feedback ([`MpcLaw`], detached), and only
//! moves requests and plans between the two, never waiting: bounded channels, `try_send` /
//! `try_recv`, no allocation per sample. Lockstep runs do not use it (the solve stays inside
//! its sample, deterministic: lockstep == offline).

use pendubot_core::laws::mpc::{MpcLaw, MpcPlan, SolveRequest};
use pendubot_core::mpc::Nmpc;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use tracing::{info, warn};

/// Workspaces of live NMPC reconfigurations (issue 15) between the parameter thread, which
/// builds a controller for each accepted change (its plan, QP and solver sized for the new
/// horizon: the allocation happens there), and whoever owns the running solver: the loop
/// (lockstep, inline solves) or the worker thread (real time), which takes it by its ticket at
/// the sample the change takes effect, warm-starts it from the running plan and swaps it in.
/// The replaced controller comes back here to be dropped by the parameter thread. Fixed slots:
/// nothing is allocated to take or return one.
pub struct Workspaces {
    store: Mutex<Store>,
}

const WORKSPACE_SLOTS: usize = 16;

struct Store {
    fresh: [Option<(u64, Nmpc)>; WORKSPACE_SLOTS],
    retired: [Option<Nmpc>; WORKSPACE_SLOTS],
}

impl Default for Workspaces {
    fn default() -> Self {
        Self {
            store: Mutex::new(Store {
                fresh: std::array::from_fn(|_| None),
                retired: std::array::from_fn(|_| None),
            }),
        }
    }
}

impl Workspaces {
    fn lock(&self) -> std::sync::MutexGuard<'_, Store> {
        self.store.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Parameter thread: the controller built for change `ticket`.
    pub fn deposit(&self, ticket: u64, n: Nmpc) -> Result<(), String> {
        let mut s = self.lock();
        let Some(slot) = s.fresh.iter_mut().find(|f| f.is_none()) else {
            return Err(format!(
                "{WORKSPACE_SLOTS} NMPC reconfigurations are pending already; nothing changed"
            ));
        };
        *slot = Some((ticket, n));
        Ok(())
    }

    /// Parameter thread: change `ticket` will not take effect (superseded); its controller is
    /// dropped here.
    pub fn discard(&self, ticket: u64) {
        let gone = {
            let mut s = self.lock();
            s.fresh
                .iter_mut()
                .find(|f| f.as_ref().is_some_and(|(t, _)| *t == ticket))
                .and_then(|f| f.take())
        };
        drop(gone);
    }

    /// Loop or worker: the controller of change `ticket` (moved out, no allocation).
    pub fn take(&self, ticket: u64) -> Option<Nmpc> {
        let mut s = self.lock();
        s.fresh
            .iter_mut()
            .find(|f| f.as_ref().is_some_and(|(t, _)| *t == ticket))
            .and_then(|f| f.take())
            .map(|(_, n)| n)
    }

    /// Loop or worker: a replaced controller, for the parameter thread to drop (dropped here
    /// only if every slot is full).
    pub fn retire(&self, n: Nmpc) {
        let mut s = self.lock();
        if let Some(slot) = s.retired.iter_mut().find(|r| r.is_none()) {
            *slot = Some(n);
        } else {
            drop(s);
            drop(n);
        }
    }

    /// Parameter thread: drops the replaced controllers.
    pub fn drain_retired(&self) {
        let mut gone: [Option<Nmpc>; WORKSPACE_SLOTS] = std::array::from_fn(|_| None);
        {
            let mut s = self.lock();
            for (g, r) in gone.iter_mut().zip(s.retired.iter_mut()) {
                *g = r.take();
            }
        }
        drop(gone);
    }
}

pub struct MpcWorker {
    requests: Option<SyncSender<SolveRequest>>,
    /// Live reconfigurations due (tickets into the [`Workspaces`]), taken by the worker before
    /// its next solve.
    reconfigs: SyncSender<u64>,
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
    pub fn start(
        law: &mut MpcLaw,
        name: &str,
        workspaces: Arc<Workspaces>,
    ) -> anyhow::Result<Option<Self>> {
        let Some(mut solver) = law.detach() else {
            return Ok(None);
        };
        let (req_tx, req_rx) = sync_channel::<SolveRequest>(1);
        let (plan_tx, plan_rx) = sync_channel::<MpcPlan>(4);
        let (cfg_tx, cfg_rx) = sync_channel::<u64>(2 * WORKSPACE_SLOTS);
        let who = name.to_string();
        let handle = std::thread::Builder::new()
            .name(format!("{name}-mpc"))
            .spawn(move || {
                while let Ok(r) = req_rx.recv() {
                    // Reconfigurations that took effect since the last solve: the new
                    // controller, built off the loop, takes over the plan here.
                    while let Ok(ticket) = cfg_rx.try_recv() {
                        match workspaces.take(ticket) {
                            Some(fresh) => {
                                if let Some(old) = solver.reconfigure(fresh) {
                                    workspaces.retire(old);
                                }
                                info!("{who}: MPC worker: reconfiguration #{ticket} swapped in before the solve of law sample {}", r.sample);
                            }
                            None => warn!("{who}: MPC worker: reconfiguration #{ticket} has no workspace: ignored"),
                        }
                    }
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
            reconfigs: cfg_tx,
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

    /// At the sample a live reconfiguration takes effect (before the law's step): the worker
    /// swaps in its controller before its next solve. No allocation, never waits.
    pub fn reconfigure(&mut self, ticket: u64) {
        if self.reconfigs.try_send(ticket).is_err() {
            warn!("MPC worker: reconfiguration #{ticket} not delivered (queue full or worker stopped)");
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
