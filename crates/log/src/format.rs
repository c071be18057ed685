//! The log format, one owner for every name a log carries: its topics and
//! the channel index of each, the type and `.msg` definition of each topic,
//! the names of its metadata records and the keys of their entries.
//!
//! Format 3 (the one written): ROS 2's conventions, as rosbag2 writes
//! MCAP ([`crate::ros2`]): `cdr` messages, `ros2msg` schemas, profile
//! `ros2`; each step of the loop is one `npd_msgs/msg/Step` message on
//! [`TOPIC_STEP`]. npd-rt's own records are `npd_msgs/msg/*` ([`crate::npd_msgs`]);
//! the viewers' topics are the standard `sensor_msgs/msg/JointState`,
//! `std_msgs/msg/String` (the URDF, [`crate::robot`]) and
//! `rcl_interfaces/msg/Log`. Formats 2 (the same, with a step's state,
//! torque and timing on three topics: [`v2`]) and 1 (JSON messages with
//! JSON schemas, before 0.2: [`v1`]) are still read.
//!
//! Depends on the message definitions only: never on the writer, the
//! reader or recovery, which all depend on this.

use crate::{npd_msgs, ros2};

/// The format version written (metadata [`meta::LOG_FORMAT`]).
pub const LOG_FORMAT: &str = "3";

/// Topic of the steps, one message a step (`npd_msgs/msg/Step`): the state
/// the plant published ([`crate::records::StateRecord`]), the torque it
/// applied ([`crate::records::TorqueRecord`]) and how the step went
/// ([`crate::records::TimingRecord`]).
pub const TOPIC_STEP: &str = "/npd/step";
/// Topic of the events ([`crate::records::EventRecord`], `npd_msgs/msg/Event`).
pub const TOPIC_EVENTS: &str = "/npd/events";
/// Topic of a step's joint state with its applied torque, for viewers and
/// ROS 2 tools, at 100 Hz (`sensor_msgs/msg/JointState`,
/// [`crate::write::JOINT_STATES_PERIOD_NS`]).
pub const TOPIC_JOINT_STATES: &str = "/joint_states";
/// Topic of the arm's URDF, written once at the start (`std_msgs/msg/String`).
pub const TOPIC_ROBOT_DESCRIPTION: &str = "/robot_description";
/// Topic of the events as log lines (`rcl_interfaces/msg/Log`).
pub const TOPIC_ROSOUT: &str = "/rosout";
/// Topic of the moving joints' frames, with `/joint_states` (`tf2_msgs/msg/TFMessage`):
/// Foxglove Studio's and Lichtblick's URDF layers move the links by `/tf`
/// only, as ROS's robot_state_publisher would give it.
pub const TOPIC_TF: &str = "/tf";

/// The topic names of format 2 (a step on three topics), which the reader
/// still takes, and the names `npd export` gives a step's three records.
pub mod v2 {
    /// `/npd/state` (`npd_msgs/msg/State`).
    pub const TOPIC_STATE: &str = "/npd/state";
    /// `/npd/torque` (`npd_msgs/msg/Torque`).
    pub const TOPIC_TORQUE: &str = "/npd/torque";
    /// `/npd/timing` (`npd_msgs/msg/StepTiming`).
    pub const TOPIC_TIMING: &str = "/npd/timing";
}

/// The topic names of format 1 (JSON), which the reader still takes.
pub mod v1 {
    /// `/joint_state` (`npd.JointState`).
    pub const TOPIC_STATE: &str = "/joint_state";
    /// `/torque` (`npd.Torque`).
    pub const TOPIC_TORQUE: &str = "/torque";
    /// `/timing` (`npd.Timing`).
    pub const TOPIC_TIMING: &str = "/timing";
    /// `/events` (`npd.Event`).
    pub const TOPIC_EVENTS: &str = "/events";
}

/// A topic of the log: its name, its type, its definition.
#[derive(Debug, Clone, Copy)]
pub struct TopicDef {
    /// The topic.
    pub topic: &'static str,
    /// The ROS 2 type (the MCAP schema name).
    pub schema_name: &'static str,
    /// The `.msg` definition, with nested types (the schema data).
    pub schema: fn() -> String,
    /// The message is the state of the run rather than a stream: a viewer
    /// joining late needs the last one (ROS 2's transient-local durability).
    pub latched: bool,
}

/// Every topic of the log, in channel order ([`channel`]).
pub const TOPICS: [TopicDef; 6] = [
    TopicDef {
        topic: TOPIC_STEP,
        schema_name: "npd_msgs/msg/Step",
        schema: || npd_msgs::STEP_SCHEMA.to_owned(),
        latched: false,
    },
    TopicDef {
        topic: TOPIC_EVENTS,
        schema_name: "npd_msgs/msg/Event",
        schema: || npd_msgs::EVENT_SCHEMA.to_owned(),
        latched: false,
    },
    TopicDef {
        topic: TOPIC_JOINT_STATES,
        schema_name: "sensor_msgs/msg/JointState",
        schema: ros2::joint_state_schema,
        latched: false,
    },
    TopicDef {
        topic: TOPIC_ROBOT_DESCRIPTION,
        schema_name: "std_msgs/msg/String",
        schema: || ros2::STRING_SCHEMA.to_owned(),
        latched: true,
    },
    TopicDef {
        topic: TOPIC_ROSOUT,
        schema_name: "rcl_interfaces/msg/Log",
        schema: ros2::log_schema,
        latched: false,
    },
    TopicDef {
        topic: TOPIC_TF,
        schema_name: "tf2_msgs/msg/TFMessage",
        schema: ros2::tf_message_schema,
        latched: false,
    },
];

/// The `offered_qos_profiles` channel metadata rosbag2 writes, so that
/// `ros2 bag play` offers each topic as it was: reliable, keep-last;
/// transient-local for a latched topic (its late subscribers get it).
pub fn offered_qos_profiles(latched: bool) -> String {
    let (depth, durability) = if latched { (1, 1) } else { (1000, 2) };
    let forever = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  \
         deadline:{forever}\n  lifespan:{forever}\n  liveliness: 1\n  \
         liveliness_lease_duration:{forever}\n  avoid_ros_namespace_conventions: false\n"
    )
}

/// Name of the metadata record of a run (its entries: [`meta`]).
pub const METADATA_NAME: &str = "npd-run";
/// Name of the metadata record that `npd recover` adds to a log it rebuilt
/// (its entries: [`meta::recovery`]).
pub const RECOVERY_METADATA_NAME: &str = "npd-recovery";

/// The attachment that holds a URDF arm's file as the run read it
/// (`/robot_description` carries a copy drawn with primitives instead of
/// its meshes, which a viewer cannot fetch from a log).
pub const ROBOT_URDF_ATTACHMENT: &str = "robot.urdf";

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
    /// The log format's version ([`super::LOG_FORMAT`]; absent: format 1).
    pub const LOG_FORMAT: &str = "log_format";

    /// The keys of the entries of the recovery record
    /// ([`super::RECOVERY_METADATA_NAME`]), which `npd recover` writes.
    pub mod recovery {
        /// The unfinished file it was rebuilt from.
        pub const SOURCE: &str = "source";
        /// Complete chunks read.
        pub const CHUNKS: &str = "chunks";
        /// Steps (states) written.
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

/// The index into [`TOPICS`] of each topic (the writer's channel, and the
/// live view's).
pub mod channel {
    /// `/npd/step`.
    pub const STEP: usize = 0;
    /// `/npd/events`.
    pub const EVENTS: usize = 1;
    /// `/joint_states`.
    pub const JOINT_STATES: usize = 2;
    /// `/robot_description`.
    pub const ROBOT_DESCRIPTION: usize = 3;
    /// `/rosout`.
    pub const ROSOUT: usize = 4;
    /// `/tf`.
    pub const TF: usize = 5;
}

/// The topics of which the live view sends every record, whatever its rate:
/// `/npd/events`, `/robot_description` and `/rosout`.
pub const EVERY_RECORD_LIVE: [usize; 3] =
    [channel::EVENTS, channel::ROBOT_DESCRIPTION, channel::ROSOUT];

#[cfg(test)]
mod tests {
    use super::*;

    /// These names are the format: a viewer's layout, a script and an old
    /// log all depend on them. Changing one is changing the format.
    #[test]
    fn the_names_are_the_published_ones() {
        let topics = TOPICS.map(|d| d.topic);
        assert_eq!(
            topics,
            [
                "/npd/step",
                "/npd/events",
                "/joint_states",
                "/robot_description",
                "/rosout",
                "/tf"
            ]
        );
        let channels = [
            (channel::STEP, TOPIC_STEP),
            (channel::EVENTS, TOPIC_EVENTS),
            (channel::JOINT_STATES, TOPIC_JOINT_STATES),
            (channel::ROBOT_DESCRIPTION, TOPIC_ROBOT_DESCRIPTION),
            (channel::ROSOUT, TOPIC_ROSOUT),
            (channel::TF, TOPIC_TF),
        ];
        for (c, topic) in channels {
            assert_eq!(TOPICS[c].topic, topic);
        }
        assert_eq!(
            [v2::TOPIC_STATE, v2::TOPIC_TORQUE, v2::TOPIC_TIMING],
            ["/npd/state", "/npd/torque", "/npd/timing"]
        );
        assert_eq!(
            [
                v1::TOPIC_STATE,
                v1::TOPIC_TORQUE,
                v1::TOPIC_TIMING,
                v1::TOPIC_EVENTS
            ],
            ["/joint_state", "/torque", "/timing", "/events"]
        );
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
            meta::LOG_FORMAT,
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
                "log_format",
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
