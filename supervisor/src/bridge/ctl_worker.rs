//! `ctl` commands from a bridge's clients, handed to the stack off the
//! bridge's telemetry loop: a command can wait seconds for a supervisor
//! that is slow or stopped (`maglev_stack::ctl::send` waits up to 3 s for
//! an answer, longer for a stack still starting), and the telemetry must
//! not stop meanwhile. One thread sends them in turn; the loop only
//! queues them, and a full queue is answered at once.

use crossbeam::channel::{bounded, Sender, TrySendError};

/// Commands that may wait for the stack at once; more are refused.
pub const CTL_QUEUE: usize = 16;

/// What a command's answer is handed to: `(done, answer)`.
pub type Reply = Box<dyn FnOnce((bool, String)) + Send>;

type Job = (Vec<String>, Reply);

/// The thread that hands the bridge's `ctl` commands to the stack.
pub struct CtlWorker {
    tx: Sender<Job>,
}

impl CtlWorker {
    /// Starts the thread; `ask` hands one command (its words) to the stack.
    /// The thread ends once the worker is dropped and its queue is done.
    pub fn spawn(
        mut ask: impl FnMut(&[String]) -> anyhow::Result<(bool, String)> + Send + 'static,
    ) -> anyhow::Result<CtlWorker> {
        let (tx, rx) = bounded::<Job>(CTL_QUEUE);
        std::thread::Builder::new()
            .name("bridge-ctl".into())
            .spawn(move || {
                for (words, reply) in rx {
                    reply(ask(&words).unwrap_or_else(|e| (false, format!("{e:#}"))));
                }
            })
            .map_err(|e| anyhow::anyhow!("cannot start the bridge's ctl thread: {e}"))?;
        Ok(CtlWorker { tx })
    }

    /// Queues `words`, whose answer goes to `reply`; never waits. With
    /// [`CTL_QUEUE`] commands already waiting, `reply` gets a refusal now.
    pub fn submit(&self, words: Vec<String>, reply: Reply) {
        match self.tx.try_send((words, reply)) {
            Ok(()) => {}
            Err(TrySendError::Full((w, reply))) => reply((
                false,
                format!(
                    "'{}' refused: {CTL_QUEUE} commands already wait for the stack; nothing changed, try again",
                    w.join(" ")
                ),
            )),
            Err(TrySendError::Disconnected((w, reply))) => reply((
                false,
                format!("'{}' refused: the bridge is ending; nothing changed", w.join(" ")),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crossbeam::channel::unbounded;

    #[test]
    fn a_stack_that_does_not_answer_blocks_no_submit_and_a_full_queue_is_refused() {
        let (release_tx, release_rx) = unbounded::<()>();
        let worker = CtlWorker::spawn(move |w: &[String]| {
            // The stack "answers" only when the test lets it.
            release_rx.recv().map_err(|e| anyhow::anyhow!("{e}"))?;
            Ok((true, format!("done: {}", w.join(" "))))
        })
        .unwrap();
        let (answers_tx, answers) = unbounded::<(usize, bool, String)>();
        // One may already be taken by the blocked thread, CTL_QUEUE wait,
        // the rest (two or three) are refused at once.
        for i in 0..CTL_QUEUE + 3 {
            let tx = answers_tx.clone();
            worker.submit(
                vec!["status".into(), i.to_string()],
                Box::new(move |(ok, text)| {
                    let _ = tx.send((i, ok, text));
                }),
            );
        }
        let refused: Vec<_> = answers.try_iter().collect();
        assert!(
            (2..=3).contains(&refused.len())
                && refused
                    .iter()
                    .all(|(_, ok, t)| !ok && t.contains("already wait")),
            "{refused:?}"
        );
        for _ in 0..CTL_QUEUE + 3 {
            release_tx.send(()).unwrap();
        }
        drop(worker);
        let done: Vec<_> = (0..CTL_QUEUE + 3 - refused.len())
            .map(|_| {
                answers
                    .recv_timeout(std::time::Duration::from_secs(60))
                    .unwrap()
            })
            .collect();
        assert!(done
            .iter()
            .all(|(i, ok, t)| *ok && t == &format!("done: status {i}")));
        // In the order submitted.
        assert!(done.windows(2).all(|w| w[0].0 < w[1].0), "{done:?}");
    }
}
