"""System commands of the ROS-TCP-Connector 0.7 protocol: names, JSON parameters and the
handshake. A frame whose destination starts with "__" is a command; its payload is a
UTF-8 JSON object.

Parsing is tolerant (unknown keys are ignored, numbers may arrive as strings, missing
optional keys take the Connector's defaults); what the bridge writes uses exactly the keys
Unity's JsonUtility expects.
"""
import hmac
import json

from .framing import encode_frame

VERSION = "v0.7.0"                      # what Unity's Connector 0.7 checks for ("v0.7.")
METADATA = json.dumps({"protocol": "ROS1"})

HANDSHAKE = "__handshake"
SUBSCRIBE = "__subscribe"
PUBLISH = "__publish"
ROS_SERVICE = "__ros_service"
UNITY_SERVICE = "__unity_service"
REQUEST = "__request"
RESPONSE = "__response"
TOPIC_LIST = "__topic_list"
REMOVE_SUBSCRIBER = "__remove_subscriber"
REMOVE_PUBLISHER = "__remove_publisher"
REMOVE_ROS_SERVICE = "__remove_ros_service"
REMOVE_UNITY_SERVICE = "__remove_unity_service"
LOG = "__log"
WARN = "__warn"
ERROR = "__error"
PING = "__ping"
PING_RESPONSE = "__ping_response"

CLIENT_COMMANDS = (HANDSHAKE, SUBSCRIBE, PUBLISH, ROS_SERVICE, UNITY_SERVICE, REQUEST, RESPONSE,
                   TOPIC_LIST, REMOVE_SUBSCRIBER, REMOVE_PUBLISHER, REMOVE_ROS_SERVICE,
                   REMOVE_UNITY_SERVICE, LOG, WARN, ERROR, PING, PING_RESPONSE)
REMOVE_COMMANDS = (REMOVE_SUBSCRIBER, REMOVE_PUBLISHER, REMOVE_ROS_SERVICE, REMOVE_UNITY_SERVICE)


class ProtocolError(ValueError):
    """A command's parameters are unusable; the text is sent back as __error."""


def is_command(dest):
    return dest.startswith("__")


def encode_command(name, params):
    return encode_frame(name, json.dumps(params, separators=(",", ":")).encode("utf-8"))


def handshake_frame():
    """The first frame the bridge sends: version and the double-encoded metadata."""
    return encode_command(HANDSHAKE, {"version": VERSION, "metadata": METADATA})


def text_frame(level, text):
    """__log, __warn or __error with {"text": ...}."""
    return encode_command(level, {"text": str(text)})


def decode_params(name, payload):
    """The JSON object of a command frame (an empty payload counts as {})."""
    if not payload:
        return {}
    try:
        params = json.loads(bytes(payload).rstrip(b"\x00").decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ProtocolError(f"{name}: parameters are not JSON ({exc})") from None
    if not isinstance(params, dict):
        raise ProtocolError(f"{name}: parameters must be a JSON object, got {type(params).__name__}")
    return params


def get_str(name, params, key, required=True, default=""):
    value = params.get(key, None)
    if value is None or value == "":
        if required:
            raise ProtocolError(f"{name}: '{key}' is missing or blank")
        return default
    if not isinstance(value, str):
        raise ProtocolError(f"{name}: '{key}' must be a string, got {value!r}")
    return value.strip()


def get_int(name, params, key, required=True, default=0):
    value = params.get(key, None)
    if value is None:
        if required:
            raise ProtocolError(f"{name}: '{key}' is missing")
        return default
    if isinstance(value, bool):
        raise ProtocolError(f"{name}: '{key}' must be an integer, got {value!r}")
    try:
        return int(value)
    except (TypeError, ValueError):
        raise ProtocolError(f"{name}: '{key}' must be an integer, got {value!r}") from None


def get_bool(name, params, key, default=False):
    value = params.get(key, default)
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)):
        return bool(value)
    if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
        return value.lower() in ("true", "1")
    raise ProtocolError(f"{name}: '{key}' must be true or false, got {value!r}")


def token_matches(params, expected):
    """Constant-time comparison of the client's {"token": ...} with the configured token."""
    given = params.get("token")
    if not isinstance(given, str):
        return False
    return hmac.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))
