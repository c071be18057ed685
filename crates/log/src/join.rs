//! Joining two topics of a log on a sequence number as they stream by, in
//! memory bounded whatever the log's length: [`SeqJoin`] in general,
//! [`StepJoin`] for the step records (each state with the torque of its
//! step); `npd replay` also joins torques with the state they answered.
//!
//! A reader: depends on the messages of [`crate::read`] and the records;
//! never on the writer.

use std::collections::{BTreeMap, VecDeque};

use npd_model::{JointVec, StepRecord};

use crate::read::Message;
use crate::records::{StateRecord, TorqueRecord};

/// How far (in seq) the looked-up side of a [`SeqJoin`] may run ahead of
/// a waiting entry before that entry is taken to have no partner. The
/// recorder writes each topic in seq order, so a partner that did not come
/// before a later seq of its stream never comes; this is the disorder
/// within one stream that is tolerated.
pub const JOIN_AHEAD: u64 = 256;
/// Looked-up entries a [`SeqJoin`] keeps behind its oldest waiting entry
/// (a torque held through misses answers an older state).
pub const JOIN_BEHIND: u64 = 4096;
/// The most entries a [`SeqJoin`] keeps waiting, or looked-up entries
/// kept, whatever the log (a log whose one topic stops): the bound of its
/// memory.
pub const JOIN_MAX_KEPT: usize = 1 << 16;

/// Joins two streams on a sequence number in memory bounded by
/// [`JOIN_MAX_KEPT`]: each entry of the driving stream (in its order) with
/// the entry of the looked-up stream that has its key, wherever the
/// latter comes in the file, as if the whole looked-up stream were in a map
/// (the last of equal keys wins). Exact for any log whose two streams are
/// each in seq order (within [`JOIN_AHEAD`]), as the recorder writes them,
/// and stay within [`JOIN_MAX_KEPT`] entries of each other.
#[derive(Debug)]
pub struct SeqJoin<A, B> {
    waiting: VecDeque<(Option<u64>, A)>,
    found: BTreeMap<u64, B>,
    max_found: Option<u64>,
    /// The key of the last entry handed out.
    last_key: Option<u64>,
}

impl<A, B> Default for SeqJoin<A, B> {
    fn default() -> Self {
        SeqJoin {
            waiting: VecDeque::new(),
            found: BTreeMap::new(),
            max_found: None,
            last_key: None,
        }
    }
}

impl<A, B: Clone> SeqJoin<A, B> {
    /// An entry of the driving stream and the key it looks up (`None`: it
    /// looks up nothing and is handed out as it comes, in order).
    pub fn drive(&mut self, key: Option<u64>, a: A, out: &mut impl FnMut(A, Option<B>)) {
        self.waiting.push_back((key, a));
        self.release(out, false);
    }

    /// An entry of the looked-up stream.
    pub fn look_up(&mut self, key: u64, b: B, out: &mut impl FnMut(A, Option<B>)) {
        self.found.insert(key, b);
        self.max_found = Some(self.max_found.map_or(key, |m| m.max(key)));
        while self.found.len() > JOIN_MAX_KEPT {
            self.found.pop_first();
        }
        self.release(out, false);
    }

    /// At the end of both streams: hands out what still waits.
    pub fn finish(&mut self, out: &mut impl FnMut(A, Option<B>)) {
        self.release(out, true);
    }

    fn release(&mut self, out: &mut impl FnMut(A, Option<B>), end: bool) {
        while let Some(&(key, _)) = self.waiting.front() {
            let partner = match key {
                None => Some(None),
                Some(k) => match self.found.get(&k) {
                    Some(b) => Some(Some(b.clone())),
                    None if end
                        || self.waiting.len() > JOIN_MAX_KEPT
                        || self
                            .max_found
                            .is_some_and(|m| m >= k.saturating_add(JOIN_AHEAD)) =>
                    {
                        Some(None)
                    }
                    None => None,
                },
            };
            let Some(partner) = partner else { break };
            let (_, a) = self.waiting.pop_front().expect("a front");
            self.last_key = key.or(self.last_key);
            out(a, partner);
        }
        // What no waiting entry (nor, in order, a later one) looks up.
        let floor = self.waiting.iter().find_map(|(k, _)| *k).or(self.last_key);
        if let Some(floor) = floor {
            let floor = floor.saturating_sub(JOIN_BEHIND);
            while self
                .found
                .first_key_value()
                .is_some_and(|(&k, _)| k < floor)
            {
                self.found.pop_first();
            }
        }
    }
}

/// The step records of a log, rebuilt as it streams by: each
/// `/joint_state` (in file order) with the `/torque` of its seq; a state
/// without one is left out.
#[derive(Debug, Default)]
pub struct StepJoin {
    join: SeqJoin<StateRecord, TorqueRecord>,
}

fn step_record(s: StateRecord, t: TorqueRecord) -> StepRecord {
    let nan = JointVec::splat(s.q.len(), f64::NAN);
    StepRecord {
        k: s.seq,
        t: s.t,
        q: s.q,
        dq: s.dq,
        tau_cmd: t.tau_cmd,
        tau: t.tau,
        kp: t.kp.unwrap_or(nan),
        kd: t.kd.unwrap_or(nan),
        e: t.e.unwrap_or(nan),
    }
}

impl StepJoin {
    /// Takes one message; hands each step completed to `out`, in order.
    pub fn push(&mut self, m: &Message, out: &mut impl FnMut(StepRecord)) {
        let mut emit = |s: StateRecord, t: Option<TorqueRecord>| {
            if let Some(t) = t {
                out(step_record(s, t));
            }
        };
        match m {
            Message::State { record, .. } => self.join.drive(Some(record.seq), *record, &mut emit),
            Message::Torque(t) => self.join.look_up(t.seq, *t, &mut emit),
            _ => {}
        }
    }

    /// At the end of the log: hands out the steps still waiting.
    pub fn finish(&mut self, out: &mut impl FnMut(StepRecord)) {
        self.join.finish(&mut |s, t: Option<TorqueRecord>| {
            if let Some(t) = t {
                out(step_record(s, t));
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn state(seq: u64) -> StateRecord {
        StateRecord {
            seq,
            t: seq as f64 * 1e-3,
            q: [seq as f64, 1.0].into(),
            dq: [0.5, -(seq as f64)].into(),
            q_target: [1.0, 1.5].into(),
        }
    }

    fn torque(seq: u64) -> TorqueRecord {
        TorqueRecord {
            seq,
            t: seq as f64 * 1e-3,
            tau_cmd: [seq as f64 * 2.0, 3.0].into(),
            tau: [1.0, 2.0].into(),
            tau_max: [600.0, 200.0].into(),
            kp: (!seq.is_multiple_of(3)).then_some([1.0, 2.0].into()),
            kd: None,
            e: Some([0.1, 0.2].into()),
            command_seq: Some(seq),
        }
    }

    /// A small deterministic generator (no dependency for a test).
    struct Lcg(u64);
    impl Lcg {
        fn below(&mut self, n: u64) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) % n
        }
    }

    /// The messages of `n` steps as a recorder may write them: each torque
    /// some steps after its state (up to `lag`), some states and torques
    /// missing.
    fn messages(n: u64, lag: u64, seed: u64) -> Vec<Message> {
        let mut rng = Lcg(seed);
        let mut out = Vec::new();
        let mut torques = std::collections::VecDeque::new();
        for k in 0..n {
            if rng.below(50) != 0 {
                out.push(Message::State {
                    log_time_ns: k,
                    record: state(k),
                });
            }
            if rng.below(40) != 0 {
                torques.push_back(k);
            }
            while torques
                .front()
                .is_some_and(|&t| t + rng.below(lag + 1) <= k)
            {
                out.push(Message::Torque(torque(torques.pop_front().unwrap())));
            }
        }
        out.extend(torques.into_iter().map(|t| Message::Torque(torque(t))));
        out
    }

    /// The reference: every state in order with the torque of its seq,
    /// looked up in a map of all of them.
    fn map_join(ms: &[Message]) -> Vec<StepRecord> {
        let torques: HashMap<u64, TorqueRecord> = ms
            .iter()
            .filter_map(|m| match m {
                Message::Torque(t) => Some((t.seq, *t)),
                _ => None,
            })
            .collect();
        ms.iter()
            .filter_map(|m| match m {
                Message::State { record, .. } => {
                    Some(step_record(*record, *torques.get(&record.seq)?))
                }
                _ => None,
            })
            .collect()
    }

    fn bits(s: &[StepRecord]) -> Vec<String> {
        s.iter().map(|s| format!("{s:?}")).collect()
    }

    #[test]
    fn the_step_join_gives_what_a_map_of_every_torque_gives() {
        for (seed, lag) in [(1, 0), (2, 3), (3, 300), (4, 5000)] {
            let ms = messages(20_000, lag, seed);
            let mut join = StepJoin::default();
            let mut got = Vec::new();
            for m in &ms {
                join.push(m, &mut |s| got.push(s));
            }
            join.finish(&mut |s| got.push(s));
            let want = map_join(&ms);
            assert!(want.len() > 18_000, "{}", want.len());
            assert_eq!(bits(&got), bits(&want), "seed {seed}, lag {lag}");
        }
    }

    #[test]
    fn a_join_keeps_only_the_steps_between_its_two_streams() {
        let mut join: SeqJoin<StateRecord, TorqueRecord> = SeqJoin::default();
        let (mut most_waiting, mut most_found, mut out) = (0, 0, 0u64);
        for m in messages(200_000, 20, 7) {
            let mut count = |_, t: Option<TorqueRecord>| out += u64::from(t.is_some());
            match m {
                Message::State { record, .. } => join.drive(Some(record.seq), record, &mut count),
                Message::Torque(t) => join.look_up(t.seq, t, &mut count),
                _ => {}
            }
            most_waiting = most_waiting.max(join.waiting.len());
            most_found = most_found.max(join.found.len());
        }
        join.finish(&mut |_, t: Option<TorqueRecord>| out += u64::from(t.is_some()));
        let ms = messages(200_000, 20, 7);
        assert_eq!(out, map_join(&ms).len() as u64);
        assert!(out > 180_000, "{out}");
        // The lag (20 steps; a torque that never comes holds the states
        // after it for JOIN_AHEAD) and what is kept behind the oldest
        // waiting state.
        assert!(most_waiting <= JOIN_AHEAD as usize + 64, "{most_waiting}");
        assert!(
            most_found <= (JOIN_BEHIND + JOIN_AHEAD) as usize + 64,
            "{most_found}"
        );
    }

    #[test]
    fn a_stream_that_stops_does_not_make_the_join_grow_without_bound() {
        let mut join: SeqJoin<StateRecord, TorqueRecord> = SeqJoin::default();
        let mut alone = 0u64;
        for k in 0..200_000 {
            join.drive(Some(k), state(k), &mut |_, t: Option<TorqueRecord>| {
                alone += u64::from(t.is_none())
            });
            assert!(join.waiting.len() <= JOIN_MAX_KEPT + 1);
        }
        join.finish(&mut |_, _| alone += 1);
        assert_eq!(alone, 200_000);
    }
}
