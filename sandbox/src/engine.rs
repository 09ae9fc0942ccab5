//! Where the loop runs: on its own thread behind the window (so the window stays interactive
//! while a frame renders), or inline, one frame per window update, for tests that assert on
//! the twin between frames. Both take the same [`Command`]s and give the same [`Snapshot`]s.

use crate::session::{Command, Session, Snapshot};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The loop's host.
pub enum Engine {
    /// On the window's thread: [`Engine::update`] runs at most one frame.
    Inline {
        /// The session.
        session: Box<Session>,
        /// The snapshot of the last update.
        latest: Box<Option<Snapshot>>,
    },
    /// On a worker thread.
    Threaded(Worker),
}

/// The loop on its own thread.
pub struct Worker {
    commands: Sender<Command>,
    latest: Arc<Mutex<Option<Snapshot>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Engine {
    /// The session inline.
    pub fn inline(session: Session) -> Self {
        Engine::Inline {
            session: Box::new(session),
            latest: Box::new(None),
        }
    }

    /// The session on a worker thread; `repaint` is called after every published snapshot
    /// (to wake the window).
    pub fn threaded(mut session: Session, repaint: Box<dyn Fn() + Send>) -> Self {
        // Behind a window the views never hold the loop up (`CTWIN_SANDBOX_VIEWS_INLINE=1`:
        // drawn on the loop's thread, as tests draw them).
        if std::env::var_os("CTWIN_SANDBOX_VIEWS_INLINE").is_none_or(|v| v != "1") {
            session.draw_views_apart();
        }
        let (commands, inbox) = channel();
        let latest = Arc::new(Mutex::new(None));
        let shared = Arc::clone(&latest);
        let thread = std::thread::Builder::new()
            .name("ctwin-sandbox-loop".into())
            .spawn(move || work(session, inbox, shared, repaint))
            .expect("spawning the loop's thread");
        Engine::Threaded(Worker {
            commands,
            latest,
            thread: Some(thread),
        })
    }

    /// Hand a command to the loop.
    pub fn send(&mut self, command: Command) {
        match self {
            Engine::Inline { session, .. } => {
                if let Err(e) = session.apply(command) {
                    session.set_message(format!("{e:#}"));
                }
            }
            Engine::Threaded(w) => {
                let _ = w.commands.send(command);
            }
        }
    }

    /// Once per window update: inline, run a frame when running; then the latest snapshot.
    pub fn update(&mut self) -> Option<Snapshot> {
        match self {
            Engine::Inline { session, latest } => {
                if session.running()
                    && let Err(e) = session.step()
                {
                    session.set_message(format!("{e:#}"));
                    let _ = session.apply(Command::Pause);
                }
                match session.snapshot(!session.running()) {
                    Ok(s) => **latest = Some(s),
                    Err(e) => session.set_message(format!("{e:#}")),
                }
                (**latest).clone()
            }
            Engine::Threaded(w) => w.latest.lock().unwrap_or_else(|p| p.into_inner()).clone(),
        }
    }

    /// The session, when it runs inline (tests).
    pub fn session(&self) -> Option<&Session> {
        match self {
            Engine::Inline { session, .. } => Some(session),
            Engine::Threaded(_) => None,
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // A closed channel ends the worker's loop.
        let (dead, _) = channel();
        self.commands = dead;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The worker: commands first, then a frame when running (paced to the speed), then a
/// snapshot for the window.
fn work(
    mut session: Session,
    inbox: Receiver<Command>,
    latest: Arc<Mutex<Option<Snapshot>>>,
    repaint: Box<dyn Fn() + Send>,
) {
    let publish = |session: &mut Session, fresh: bool| {
        match session.snapshot(fresh) {
            Ok(s) => *latest.lock().unwrap_or_else(|p| p.into_inner()) = Some(s),
            Err(e) => session.set_message(format!("{e:#}")),
        }
        repaint();
    };
    publish(&mut session, true);
    let mut next_frame = Instant::now();
    loop {
        // Paused, the worker sleeps until told something.
        let first = if session.running() {
            match inbox.try_recv() {
                Ok(c) => Some(c),
                Err(std::sync::mpsc::TryRecvError::Empty) => None,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
            }
        } else {
            match inbox.recv_timeout(Duration::from_millis(200)) {
                Ok(c) => Some(c),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => None,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
            }
        };
        let mut changed = false;
        for command in first.into_iter().chain(inbox.try_iter()) {
            changed = true;
            if let Err(e) = session.apply(command) {
                session.set_message(format!("{e:#}"));
            }
        }
        if session.running() {
            let speed = session.speed();
            if speed > 0.0 {
                let now = Instant::now();
                if next_frame > now {
                    std::thread::sleep(next_frame - now);
                }
                let period = Duration::from_secs_f64(session.dt() / speed);
                next_frame = next_frame.max(now) + period;
                // Behind by more than a frame: do not run to catch up.
                next_frame = next_frame.min(Instant::now() + period);
            }
            if let Err(e) = session.step() {
                session.set_message(format!("{e:#}"));
                let _ = session.apply(Command::Pause);
            }
            publish(&mut session, false);
        } else if changed {
            publish(&mut session, true);
        } else if session.views_drawn() {
            publish(&mut session, false);
        }
    }
}
