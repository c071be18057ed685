//! The log format, one owner for every name a log carries: its topics and
//! the channel index of each, the JSON schema of each topic, the names of
//! its metadata records and the keys of their entries.
//!
//! Messages are `json` with `jsonschema` schemas, so Foxglove opens and
//! plots the file with no plugin. The records themselves are in
//! [`crate::records`] (the loop's topics) and [`crate::foxglove`] (the 3D
//! view and log lines).
//!
//! Depends on [`crate::foxglove`] (for its schemas) only: never on the
//! writer, the reader or recovery, which all depend on this.

use crate::foxglove;

/// Topic of the joint states ([`crate::records::StateRecord`]).
pub const TOPIC_STATE: &str = "/joint_state";
/// Topic of the torques ([`crate::records::TorqueRecord`]).
pub const TOPIC_TORQUE: &str = "/torque";
/// Topic of the loop timing ([`crate::records::TimingRecord`]).
pub const TOPIC_TIMING: &str = "/timing";
/// Topic of the events ([`crate::records::EventRecord`]).
pub const TOPIC_EVENTS: &str = "/events";
/// Topic of the frame transforms ([`foxglove::FrameTransforms`]).
pub const TOPIC_TF: &str = "/tf";
/// Topic of the 3D scene: links, masses, the target arm ([`foxglove::SceneUpdate`]).
pub const TOPIC_ARM: &str = "/arm";
/// Topic of the events as log lines ([`foxglove::Log`]).
pub const TOPIC_LOG: &str = "/log";

/// Name of the metadata record of a run (its entries: [`meta`]).
pub const METADATA_NAME: &str = "npd-run";
/// Name of the metadata record that `npd recover` adds to a log it rebuilt
/// (its entries: [`meta::recovery`]).
pub const RECOVERY_METADATA_NAME: &str = "npd-recovery";

/// The keys of the entries of the run's metadata record ([`METADATA_NAME`]),
/// which the recorder writes and the commands read back.
pub mod meta {
    /// The config file's text, as the run loaded it.
    pub const CONFIG: &str = "config";
    /// The path of the config file.
    pub const CONFIG_PATH: &str = "config_path";
    /// The run mode (`lockstep`, `realtime`).
    pub const MODE: &str = "mode";
    /// The log's timeline (`wall-clock`, `simulated`).
    pub const LOG_TIME: &str = "log_time";
    /// How the plant waits for its next step.
    pub const WAKE: &str = "wake";
    /// The run's length, s.
    pub const DURATION_S: &str = "duration_s";
    /// The loop rate, Hz.
    pub const RATE_HZ: &str = "rate_hz";
    /// The planned number of steps.
    pub const STEPS: &str = "steps";
    /// The control law's kind, or `external`.
    pub const CONTROLLER: &str = "controller";
    /// The command line of an external controller (only then).
    pub const CONTROLLER_COMMAND: &str = "controller_command";
    /// The run's id.
    pub const RUN_ID: &str = "run_id";
    /// The machine's host name.
    pub const HOST: &str = "host";
    /// The program that wrote the log.
    pub const PROGRAM: &str = "program";
    /// Its version.
    pub const VERSION: &str = "version";
    /// The wire protocol's version.
    pub const PROTOCOL_VERSION: &str = "protocol_version";

    /// The keys of the entries of the recovery record
    /// ([`super::RECOVERY_METADATA_NAME`]), which `npd recover` writes.
    pub mod recovery {
        /// The unfinished file it was rebuilt from.
        pub const SOURCE: &str = "source";
        /// Complete chunks read.
        pub const CHUNKS: &str = "chunks";
        /// Steps (`/joint_state` messages) written.
        pub const STEPS: &str = "steps";
        /// Whether the file ended inside a record.
        pub const TORN_END: &str = "torn_end";
        /// What was skipped, `; `-separated.
        pub const SKIPPED: &str = "skipped";
        /// The program that rebuilt it.
        pub const PROGRAM: &str = "program";
        /// Its version.
        pub const VERSION: &str = "version";
    }
}

// One JSON type per field, no `null`, no `oneOf`, no `$ref`: the JSON-schema
// parser of Foxglove and Lichtblick accepts nothing else. A field that can be
// absent is left out of `required`.
const STATE_SCHEMA: &str = r#"{"title":"npd.JointState","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"q":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint positions [rad]"},"dq":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint velocities [rad/s]"},"q_target":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"target joint positions q_d [rad]"}},"required":["seq","t","q","dq","q_target"],"additionalProperties":false}"#;
const TORQUE_SCHEMA: &str = r#"{"title":"npd.Torque","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"tau_cmd":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"commanded torque before saturation [N m]"},"tau":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"applied torque [N m]"},"tau_max":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"saturation limit: applied torques lie in [-tau_max, tau_max] [N m]"},"kp":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"proportional gain in force, eq. (3); absent without a controller message"},"kd":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"derivative gain in force, eq. (4)"},"e":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"position error [rad]"},"command_seq":{"type":"integer","minimum":0,"description":"seq of the controller message applied"}},"required":["seq","t","tau_cmd","tau","tau_max"],"additionalProperties":false}"#;
const TIMING_SCHEMA: &str = r#"{"title":"npd.Timing","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"wake_late_ns":{"type":"integer"},"round_trip_ns":{"type":"integer","minimum":0},"compute_ns":{"type":"integer","minimum":0},"physics_ns":{"type":"integer","minimum":0},"state_latency_ns":{"type":"integer","minimum":0},"deadline_miss":{"type":"boolean"},"torque_rejected":{"type":"boolean"},"safe_action":{"type":"boolean"}},"required":["seq","t","wake_late_ns","round_trip_ns","compute_ns","physics_ns","state_latency_ns","deadline_miss","torque_rejected","safe_action"],"additionalProperties":false}"#;
const EVENT_SCHEMA: &str = r#"{"title":"npd.Event","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step the event belongs to"},"t":{"type":"number","description":"simulated time [s]"},"kind":{"type":"string"},"source":{"type":"string"},"message":{"type":"string"}},"required":["seq","t","kind","source","message"],"additionalProperties":false}"#;

/// The JSON schema of each topic, as written into the log: the loop's
/// records, then the Foxglove view of them ([`crate::foxglove`]).
pub const SCHEMAS: [(&str, &str, &str); 7] = [
    (TOPIC_STATE, "npd.JointState", STATE_SCHEMA),
    (TOPIC_TORQUE, "npd.Torque", TORQUE_SCHEMA),
    (TOPIC_TIMING, "npd.Timing", TIMING_SCHEMA),
    (TOPIC_EVENTS, "npd.Event", EVENT_SCHEMA),
    (
        TOPIC_TF,
        "foxglove.FrameTransforms",
        foxglove::FRAME_TRANSFORMS_SCHEMA,
    ),
    (
        TOPIC_ARM,
        "foxglove.SceneUpdate",
        foxglove::SCENE_UPDATE_SCHEMA,
    ),
    (TOPIC_LOG, "foxglove.Log", foxglove::LOG_SCHEMA),
];

/// The index into [`SCHEMAS`] of each topic (the writer's channel, and the
/// live view's).
pub mod channel {
    /// `/joint_state`.
    pub const STATE: usize = 0;
    /// `/torque`.
    pub const TORQUE: usize = 1;
    /// `/timing`.
    pub const TIMING: usize = 2;
    /// `/events`.
    pub const EVENTS: usize = 3;
    /// `/tf`.
    pub const TF: usize = 4;
    /// `/arm`.
    pub const ARM: usize = 5;
    /// `/log`.
    pub const LOG: usize = 6;
}

/// The topics of which the live view sends every record, whatever its rate:
/// `/events` and `/log`.
pub const EVERY_RECORD_LIVE: [usize; 2] = [channel::EVENTS, channel::LOG];

#[cfg(test)]
mod tests {
    use super::*;

    /// These names are the format: a viewer's layout, a script and an old
    /// log all depend on them. Changing one is changing the format.
    #[test]
    fn the_names_are_the_published_ones() {
        let topics = SCHEMAS.map(|(topic, _, _)| topic);
        assert_eq!(
            topics,
            [
                "/joint_state",
                "/torque",
                "/timing",
                "/events",
                "/tf",
                "/arm",
                "/log"
            ]
        );
        let channels = [
            (channel::STATE, TOPIC_STATE),
            (channel::TORQUE, TOPIC_TORQUE),
            (channel::TIMING, TOPIC_TIMING),
            (channel::EVENTS, TOPIC_EVENTS),
            (channel::TF, TOPIC_TF),
            (channel::ARM, TOPIC_ARM),
            (channel::LOG, TOPIC_LOG),
        ];
        for (c, topic) in channels {
            assert_eq!(SCHEMAS[c].0, topic);
        }
        assert_eq!(
            (METADATA_NAME, RECOVERY_METADATA_NAME),
            ("npd-run", "npd-recovery")
        );
        let keys = [
            meta::CONFIG,
            meta::CONFIG_PATH,
            meta::MODE,
            meta::LOG_TIME,
            meta::WAKE,
            meta::DURATION_S,
            meta::RATE_HZ,
            meta::STEPS,
            meta::CONTROLLER,
            meta::CONTROLLER_COMMAND,
            meta::RUN_ID,
            meta::HOST,
            meta::PROGRAM,
            meta::VERSION,
            meta::PROTOCOL_VERSION,
        ];
        assert_eq!(
            keys,
            [
                "config",
                "config_path",
                "mode",
                "log_time",
                "wake",
                "duration_s",
                "rate_hz",
                "steps",
                "controller",
                "controller_command",
                "run_id",
                "host",
                "program",
                "version",
                "protocol_version",
            ]
        );
        use meta::recovery as r;
        assert_eq!(
            [
                r::SOURCE,
                r::CHUNKS,
                r::STEPS,
                r::TORN_END,
                r::SKIPPED,
                r::PROGRAM,
                r::VERSION
            ],
            [
                "source", "chunks", "steps", "torn_end", "skipped", "program", "version"
            ]
        );
    }
}
