"""The names npd-rt's processes share, as the Rust side spells them in
crates/protocol/src/names.rs and services.rs; the test suite checks that
these equal the Rust ones (`_names()` gives them)."""

#: The environment `npd run` gives a controller it starts (docs/protocol.md).
ENV_CONFIG = "NPD_CONFIG"
ENV_RUN_ID = "NPD_RUN_ID"
ENV_RUNS_ROOT = "NPD_RUNS_ROOT"
ENV_OUT = "NPD_OUT"
ENV_MODE = "NPD_MODE"
ENV_RATE_HZ = "NPD_RATE_HZ"
ENV_DURATION_S = "NPD_DURATION_S"
ENV_WAKE = "NPD_WAKE"
ENV_PROTOCOL_VERSION = "NPD_PROTOCOL_VERSION"

#: The directory under which every run keeps its iceoryx2 root, unless
#: NPD_RUNS_ROOT says otherwise.
RUNS_ROOT = "/tmp/npd-rt"

#: The controller's iceoryx2 node name: the plant and the recorder take a
#: controller for alive while a node of this name is.
NODE_CONTROLLER = "controller"

#: The loop's services, by their last name component.
TOPICS = ("state", "torque", "step", "events", "state_ready", "torque_ready")


def shm_prefix(run_id):
    """The prefix of run `run_id`'s shared-memory files."""
    return f"npd_{run_id}_"


def service_name(run_id, topic):
    """The iceoryx2 service name of `topic` in run `run_id`."""
    return f"npd/{run_id}/{topic}"


def _names():
    env = {k[len("ENV_"):]: v for k, v in globals().items() if k.startswith("ENV_")}
    return {
        "env": env,
        "runs_root": RUNS_ROOT,
        "shm_prefix": shm_prefix("RUN"),
        "services": [service_name("RUN", t) for t in TOPICS],
        "node_controller": NODE_CONTROLLER,
    }
