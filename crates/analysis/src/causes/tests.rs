//! The rules of [`super`] on constructed misses and samples.

use super::*;

const MS: u64 = 1_000_000;
const T: Timing = Timing {
    period_ns: MS,
    budget_ns: MS / 2,
    steal_resolution_ns: 10 * MS,
    last_step: 10_000,
};

fn miss(step: u64, answer: Option<LateAnswer>) -> MissRecord {
    MissRecord {
        step,
        publish_mono_ns: 1_000 * MS + step * MS,
        plant_late_ns: 20_000,
        answer,
        wrong_answers: 0,
        earlier_answers: 0,
    }
}

fn quiet_samples() -> Vec<MachineSample> {
    (0..3000)
        .map(|i| MachineSample {
            mono_ns: i * MS,
            plant_cpu_steal_ns: 0,
            controller_cpu_steal_ns: 0,
            controller_involuntary_switches: 7,
            controller_cpu_ns: i * MS / 100,
            controller_run_delay_ns: 0,
            plant_run_delay_ns: 0,
            plant_involuntary_switches: 3,
            controller_samples: i,
            controller_asleep_samples: 0,
        })
        .collect()
}

fn answer(state_latency_ns: u64, compute_ns: u64) -> Option<LateAnswer> {
    Some(LateAnswer {
        state_latency_ns: Some(state_latency_ns),
        compute_ns,
        round_trip_ns: MS,
        answer_published_ns: None,
    })
}

#[test]
fn a_gap_between_state_and_answer_is_the_machines_only_if_the_controller_was_awake() {
    let mut asleep = quiet_samples();
    for (i, s) in asleep.iter_mut().enumerate() {
        s.controller_asleep_samples = i as u64 * 9 / 10;
    }
    // A 2.9 ms gap between receipt and answer with 1 % CPU: the machine's
    // when it was awake (not run), its own sleep when it was asleep.
    let mut gap = answer(50_000, 2_000);
    gap.as_mut().unwrap().answer_published_ns = Some(2_950_000);
    assert_eq!(
        classify(&[miss(30, gap)], &quiet_samples(), T),
        vec![MissCause::Machine]
    );
    assert_eq!(
        classify(&[miss(30, gap)], &asleep, T),
        vec![MissCause::ControllerLate]
    );
    // Asleep, a state that claims it came late is still the delivery's:
    // a controller waiting for its next state is asleep too.
    assert_eq!(
        classify(&[miss(30, answer(MS * 8 / 10, 2_000))], &asleep, T),
        vec![MissCause::StateLate]
    );
}

#[test]
fn a_state_that_went_out_while_the_controller_was_busy_with_an_earlier_one_is_its_own() {
    // Claimed late, but an answer to an earlier state came after this
    // one's publication: the controller's backlog.
    let mut m = miss(33, answer(MS * 8 / 10, 2_000));
    m.earlier_answers = 1;
    assert_eq!(
        classify(&[m], &quiet_samples(), T),
        vec![MissCause::ControllerLate]
    );
    // Without the answer: the same.
    let mut m = miss(33, None);
    m.earlier_answers = 1;
    assert_eq!(
        classify(&[m], &quiet_samples(), T),
        vec![MissCause::ControllerLate]
    );
}

#[test]
fn a_stall_absolves_the_silence_near_it_not_a_long_silence_after_it() {
    // Steps 100-199 miss; step 100's answer says both clocks jumped
    // (the machine); the rest have no answer and the run ends at 199.
    let end = Timing {
        last_step: 199,
        ..T
    };
    let mut first = miss(100, answer(600_000, 2_000));
    first.plant_late_ns = 700_000;
    let misses: Vec<_> = std::iter::once(first)
        .chain((101..200).map(|k| miss(k, None)))
        .collect();
    let causes = classify(&misses, &quiet_samples(), end);
    assert_eq!(causes[0], MissCause::Machine);
    assert!(causes[1..=10].iter().all(|c| *c == MissCause::Machine));
    assert!(
        causes[11..]
            .iter()
            .all(|c| *c == MissCause::ControllerSilent)
    );
    // The backlog behind a stalled state is the stall's too.
    let mut stalled = miss(100, answer(600_000, 2_000));
    stalled.plant_late_ns = 700_000;
    let mut behind = miss(101, answer(MS * 8 / 10, 2_000));
    behind.earlier_answers = 1;
    assert_eq!(
        classify(&[stalled, behind], &quiet_samples(), T),
        vec![MissCause::Machine; 2]
    );
}

#[test]
fn answers_with_the_wrong_seq_are_the_controllers() {
    // Duplicates came while the plant waited for step 30.
    let mut dup = miss(30, None);
    dup.wrong_answers = 3;
    assert_eq!(
        classify(&[dup], &quiet_samples(), T),
        vec![MissCause::ControllerWrongSeq]
    );
    // Its late answer says it took state 30 1.05 periods after it went
    // out, when state 31 was out: it answered a stale seq.
    assert_eq!(
        classify(&[miss(30, answer(MS + 50_000, 2_000))], &quiet_samples(), T),
        vec![MissCause::ControllerWrongSeq]
    );
    // In lockstep the next state goes out as soon as the plant gives up
    // waiting, well within a period: an answer whose state was taken after
    // that (the controller answered state 31 with seq 30) is stale too.
    let mut lockstep = [miss(30, answer(80_000, 2_000)), miss(31, None)];
    lockstep[1].publish_mono_ns = lockstep[0].publish_mono_ns + 60_000;
    assert_eq!(
        classify(&lockstep, &quiet_samples(), T)[0],
        MissCause::ControllerWrongSeq
    );
    // Taken before the next state was out, and answered late: not stale.
    lockstep[0].answer = answer(40_000, 2_000);
    assert_ne!(
        classify(&lockstep, &quiet_samples(), T)[0],
        MissCause::ControllerWrongSeq
    );
    // Taken late but within the period: the state's way there.
    assert_eq!(
        classify(&[miss(30, answer(MS - 50_000, 2_000))], &quiet_samples(), T),
        vec![MissCause::StateLate]
    );
    // The machine's evidence comes first: a stalled controller skips.
    let mut stolen = quiet_samples();
    for (i, s) in stolen.iter_mut().enumerate() {
        s.controller_cpu_steal_ns = i as u64 * MS;
    }
    let mut dup = miss(30, None);
    dup.wrong_answers = 3;
    assert_eq!(classify(&[dup], &stolen, T), vec![MissCause::Machine]);
}

#[test]
fn an_answer_published_in_time_but_taken_late_is_not_the_controllers() {
    let mut a = answer(50_000, 2_000);
    a.as_mut().unwrap().answer_published_ns = Some(60_000);
    assert_eq!(
        classify(&[miss(30, a)], &quiet_samples(), T),
        vec![MissCause::StateLate]
    );
    // Published late, the delivery (375 µs) the larger share: the
    // state's way there.
    let mut d = answer(375_000, 0);
    d.as_mut().unwrap().answer_published_ns = Some(524_000);
    assert_eq!(
        classify(&[miss(30, d)], &quiet_samples(), T),
        vec![MissCause::StateLate]
    );
    // Published late, with CPU time to account for the gap: its own doing.
    a.as_mut().unwrap().answer_published_ns = Some(700_000);
    let mut busy = quiet_samples();
    for (i, s) in busy.iter_mut().enumerate() {
        s.controller_cpu_ns = i as u64 * MS / 4;
    }
    assert_eq!(
        classify(&[miss(30, a)], &busy, T),
        vec![MissCause::ControllerLate]
    );
    // Published 2.9 ms after receiving with 1 % CPU: it was not run.
    a.as_mut().unwrap().answer_published_ns = Some(2_950_000);
    assert_eq!(
        classify(&[miss(30, a)], &quiet_samples(), T),
        vec![MissCause::Machine]
    );
}

#[test]
fn a_controller_stopped_between_state_and_answer_is_not_the_machine() {
    // SIGSTOP lands after the controller took state 100 and before it
    // published: its answer comes 300 ms late, then 299 silent steps.
    // Steal (10 ms ticks) saw no stall, so the machine did run it.
    let mut late = answer(60_000, 3_000);
    late.as_mut().unwrap().answer_published_ns = Some(300 * MS);
    let misses: Vec<_> = std::iter::once(miss(100, late))
        .chain((101..400).map(|k| miss(k, None)))
        .collect();
    let causes = classify(&misses, &quiet_samples(), T);
    assert_eq!(causes[0], MissCause::ControllerLate);
    assert!(
        causes[1..]
            .iter()
            .all(|c| *c == MissCause::ControllerSilent),
        "{:?}",
        &causes[..5]
    );
}

#[test]
fn a_dead_controllers_outage_is_its_silence_whatever_a_restart_did_to_the_counters() {
    // Killed at step 100 (seen dead 5 ms later), restarted at step 230,
    // answering again from 237; the restarted process's start-up run
    // delay (100 ms) shows as a rise over the outage.
    let misses: Vec<_> = (100..237).map(|k| miss(k, None)).collect();
    let mut samples = quiet_samples();
    for s in &mut samples[1230..] {
        s.controller_run_delay_ns = 100 * MS;
    }
    let mut explained = explain(&misses, &samples, T);
    assert!(
        explained.iter().all(|e| e.cause == MissCause::Preempted),
        "the samples alone blame the machine"
    );
    let died = 1_000 * MS + 105 * MS;
    let restarted = 1_000 * MS + 230 * MS;
    // An episode elsewhere keeps its cause.
    let mut other = explain(&[miss(900, None)], &quiet_samples(), T);
    let before = other[0].cause;
    dead_controller(&mut other, &[(died, restarted)], T);
    assert_eq!(other[0].cause, before);
    dead_controller(&mut explained, &[(died, restarted)], T);
    assert!(
        explained
            .iter()
            .all(|e| e.cause == MissCause::ControllerSilent)
    );
}

#[test]
fn a_hung_controller_is_silent_even_when_a_steal_tick_falls_in_its_outage() {
    // 300 consecutive misses, no answer; one 10 ms tick of steal in the
    // middle cannot explain 300 ms.
    let misses: Vec<_> = (100..400).map(|k| miss(k, None)).collect();
    let mut samples = quiet_samples();
    for s in &mut samples[1250..] {
        s.controller_cpu_steal_ns = 10 * MS;
    }
    let causes = classify(&misses, &samples, T);
    assert!(
        causes.iter().all(|c| *c == MissCause::ControllerSilent),
        "{causes:?}"
    );
    assert!(causes.iter().all(|c| c.is_controllers()));
}

#[test]
fn steal_that_covers_an_episode_makes_every_miss_of_it_the_machines() {
    // 3 misses in a row (steps 500-502); 20 ms of steal on the
    // controller's CPU in that window; only the last state was answered,
    // taken 0.8 ms after its publication (within its period: taken a
    // period or more late, it would be a stale seq, since the next
    // state was out by then).
    let misses = vec![
        miss(500, None),
        miss(501, None),
        miss(502, answer(8 * MS / 10, 2_000)),
    ];
    let mut samples = quiet_samples();
    for s in &mut samples[1501..] {
        s.controller_cpu_steal_ns = 20 * MS;
    }
    let causes = classify(&misses, &samples, T);
    assert_eq!(causes, vec![MissCause::Machine; 3]);
    // Without the steal, a short idle episode that the controller ends
    // by answering is a late wake-up ...
    let causes = classify(&misses, &quiet_samples(), T);
    assert_eq!(causes, vec![MissCause::StateLate; 3]);
    // ... but one it never ends (the run ended first) is its silence.
    let end = Timing {
        last_step: 502,
        ..T
    };
    let causes = classify(&misses, &quiet_samples(), end);
    assert_eq!(
        causes,
        vec![
            MissCause::ControllerSilent,
            MissCause::ControllerSilent,
            MissCause::StateLate
        ]
    );
}

#[test]
fn both_clocks_jumping_is_the_machine_and_the_plant_alone_is_plant_late() {
    let mut m = miss(10, answer(5 * MS, 2_000));
    m.plant_late_ns = 40 * MS as i64;
    assert_eq!(
        classify(&[m], &quiet_samples(), T),
        vec![MissCause::Machine]
    );
    m.answer = answer(100_000, 2_000);
    assert_eq!(
        classify(&[m], &quiet_samples(), T),
        vec![MissCause::PlantLate]
    );
}

#[test]
fn the_answers_timestamps_tell_state_compute_and_publication_apart() {
    let misses = [
        miss(10, answer(600_000, 2_000)),
        miss(20, answer(50_000, 300_000)),
        miss(30, answer(50_000, 2_000)),
    ];
    assert_eq!(
        classify(&misses, &quiet_samples(), T),
        vec![
            MissCause::StateLate,
            MissCause::ControllerCompute,
            MissCause::ControllerLate
        ]
    );
}

#[test]
fn an_involuntary_switch_of_the_controller_is_preemption() {
    let mut samples = quiet_samples();
    for s in &mut samples[1011..] {
        s.controller_involuntary_switches = 8;
    }
    assert_eq!(
        classify(&[miss(10, None)], &samples, T),
        vec![MissCause::Preempted]
    );
    // A switch does not explain a controller that never answers again.
    let end = Timing { last_step: 10, ..T };
    assert_eq!(
        classify(&[miss(10, None)], &samples, end),
        vec![MissCause::ControllerSilent]
    );
    // A switch long after the miss is not its cause.
    assert_eq!(
        classify(&[miss(500, None)], &samples, T),
        vec![MissCause::StateLate]
    );
}

#[test]
fn waiting_runnable_for_a_cpu_is_preemption() {
    let mut samples = quiet_samples();
    for (i, s) in samples.iter_mut().enumerate() {
        s.controller_run_delay_ns = i as u64 * MS * 9 / 10;
    }
    assert_eq!(
        classify(&[miss(500, None)], &samples, T),
        vec![MissCause::Preempted]
    );
}

#[test]
fn a_controller_that_runs_without_answering_is_late_not_silent() {
    let mut samples = quiet_samples();
    for (i, s) in samples.iter_mut().enumerate() {
        s.controller_cpu_ns = i as u64 * MS;
    }
    let misses: Vec<_> = (100..110).map(|k| miss(k, None)).collect();
    let causes = classify(&misses, &samples, T);
    assert!(
        causes.iter().all(|c| *c == MissCause::ControllerLate),
        "{causes:?}"
    );
}

#[test]
fn a_late_wake_up_is_the_machines_the_preempters_or_the_timers() {
    let late = |k: u64, ns: u64| LateWakeup {
        step: k,
        scheduled_mono_ns: 1_000 * MS + k * MS,
        late_ns: ns,
    };
    let mut samples = quiet_samples();
    // 20 ms of steal on the plant's CPU around step 100.
    for s in &mut samples[1101..] {
        s.plant_cpu_steal_ns = 20 * MS;
    }
    // 3 ms of run delay around step 500.
    for s in &mut samples[1501..] {
        s.plant_run_delay_ns = 3 * MS;
    }
    let w = [late(100, 25 * MS), late(500, 4 * MS), late(900, 2 * MS)];
    assert_eq!(
        classify_wakeups(&w, &samples, T),
        vec![
            WakeupCause::Machine,
            WakeupCause::Preempted,
            WakeupCause::Timer
        ]
    );
    // 20 ms of steal does not explain a wake-up 40 ms late.
    assert_eq!(
        classify_wakeups(&[late(100, 40 * MS)], &samples, T),
        vec![WakeupCause::Timer]
    );
    let c = count_wakeups(&classify_wakeups(&w, &samples, T));
    assert_eq!(c.values().sum::<u64>(), 3);
}

#[test]
fn counts_name_every_cause_and_sum_to_the_misses() {
    let c = count(&[MissCause::Machine, MissCause::Machine, MissCause::StateLate]);
    assert_eq!(c.len(), MissCause::ALL.len());
    assert_eq!(c["machine"], 2);
    assert_eq!(c["state_late"], 1);
    assert_eq!(c.values().sum::<u64>(), 3);
}

proptest::proptest! {
    /// The samples `evidence` keeps classify every miss and wake-up as
    /// all of them do (the reference: `explain` on every sample).
    #[test]
    fn the_evidence_classifies_as_every_sample_does(
        gaps in proptest::collection::vec(1u64..8_000_000, 50..400),
        rises in proptest::collection::vec((0u64..3, 0u64..2_000_000, 0u64..3_000_000, 0u64..2), 400),
        steps in proptest::collection::btree_set(0u64..1500, 0..40),
        answers in proptest::collection::vec(proptest::option::of((0u64..900_000, 0u64..600_000)), 40),
        wakes in proptest::collection::vec((0u64..1500, 0u64..30_000_000), 0..10),
    ) {
        let mut samples = Vec::new();
        let (mut mono, mut c) = (900 * MS, [0u64; 4]);
        for (i, g) in gaps.iter().enumerate() {
            let r = rises[i];
            mono += g;
            c[0] += r.0 * 10 * MS;
            c[1] += r.1;
            c[2] += r.2;
            c[3] += r.3;
            samples.push(MachineSample {
                mono_ns: mono,
                plant_cpu_steal_ns: c[0],
                controller_cpu_steal_ns: c[0] / 2,
                controller_involuntary_switches: c[3],
                controller_cpu_ns: c[1],
                controller_run_delay_ns: c[2],
                plant_run_delay_ns: c[2] / 3,
                plant_involuntary_switches: c[3] / 2,
                controller_samples: mono / (5 * MS),
                controller_asleep_samples: 0,
            });
        }
        let misses: Vec<MissRecord> = steps
            .iter()
            .zip(&answers)
            .map(|(&k, a)| miss(k, a.and_then(|(l, c)| answer(l, c))))
            .collect();
        let late: Vec<LateWakeup> = wakes
            .iter()
            .map(|&(k, ns)| LateWakeup {
                step: k,
                scheduled_mono_ns: 1_000 * MS + k * MS,
                late_ns: ns,
            })
            .collect();
        let kept = evidence(samples.iter().copied(), &windows(&misses, &late, T));
        proptest::prop_assert!(kept.len() <= 2 * (2 * misses.len() + late.len()));
        let all: Vec<(MissCause, Rise)> =
            explain(&misses, &samples, T).iter().map(|e| (e.cause, e.episode)).collect();
        let few: Vec<(MissCause, Rise)> =
            explain(&misses, &kept, T).iter().map(|e| (e.cause, e.episode)).collect();
        proptest::prop_assert_eq!(all, few);
        proptest::prop_assert_eq!(
            classify_wakeups(&late, &samples, T),
            classify_wakeups(&late, &kept, T)
        );
    }
}

#[test]
fn in_lockstep_every_miss_is_the_controllers_and_a_stale_answer_its_wrong_seq() {
    // Whatever the machine did: steal all along.
    let mut stolen = quiet_samples();
    for (i, s) in stolen.iter_mut().enumerate() {
        s.controller_cpu_steal_ns = i as u64 * MS;
    }
    // Step 40 answered (late) with its state taken after state 41 was out;
    // step 41 answered late, taken in time; step 42 never answered.
    let mut m = [
        miss(40, answer(80_000, 2_000)),
        miss(41, answer(10_000, 2_000)),
        miss(42, None),
    ];
    m[1].publish_mono_ns = m[0].publish_mono_ns + 60_000;
    m[2].publish_mono_ns = m[1].publish_mono_ns + 60_000;
    let mut explained = explain(&m, &stolen, T);
    lockstep(&mut explained, T);
    let causes: Vec<MissCause> = explained.iter().map(|e| e.cause).collect();
    assert_eq!(
        causes,
        [
            MissCause::ControllerWrongSeq,
            MissCause::ControllerLate,
            MissCause::ControllerSilent
        ]
    );
}
