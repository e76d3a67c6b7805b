"""The channels a recording and the live server log on, with Foxglove's well-known schemas.

======================  ==========================  ==========================================
topic                   schema (encoding)           one message a step
======================  ==========================  ==========================================
``/swarm/scene``        ``foxglove.SceneUpdate``    sensors, target, links, constraint,
                        (protobuf)                  tracking estimate and covariance
``/swarm/tf``           ``foxglove.FrameTransforms``  ``world`` -> ``sensor<i>``, ``target``
                        (protobuf)
``/swarm/figures``      ``swarm.Figures``           step, t, optimality_error,
                        (JSON, jsonschema)          consensus_error, V_E[, edges, bytes]
======================  ==========================  ==========================================

Every message's log time is the step's simulated time in ns (:attr:`Frame.log_time`). A
recording has every step; the live server (:mod:`agents.record.live`) logs the steps of the
monitor's snapshots, a few a second.
"""

import json

from agents.record.scene import FIGURE_FIELDS, figures, frame_transforms, scene_update

__all__ = ["FIGURES_SCHEMA", "FIGURES_TOPIC", "SCENE_TOPIC", "TF_TOPIC", "Channels"]

SCENE_TOPIC, TF_TOPIC, FIGURES_TOPIC = "/swarm/scene", "/swarm/tf", "/swarm/figures"
_NUMBER = {"type": ["number", "null"]}
#: The JSON schema of the figures channel (what Foxglove's Plot panel offers as message paths).
FIGURES_SCHEMA = {
    "title": "swarm.Figures",
    "type": "object",
    "properties": {"step": {"type": "integer"}, "t": {"type": "number"},
                   **{name: _NUMBER for name in FIGURE_FIELDS}},
    "required": ["step", "t"],
}


class Channels:
    """The three channels on one ``foxglove.Context`` (an MCAP file, a server)."""

    def __init__(self, context):
        from foxglove import Channel, Schema
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.scene = SceneUpdateChannel(SCENE_TOPIC, context=context)
        self.tf = FrameTransformsChannel(TF_TOPIC, context=context)
        schema = Schema(name="swarm.Figures", encoding="jsonschema", data=json.dumps(FIGURES_SCHEMA).encode())
        self.figures = Channel(FIGURES_TOPIC, schema=schema, message_encoding="json", context=context)

    def log(self, stage, frame):
        """Log one frame on the three channels at its simulated time."""
        t = frame.log_time
        self.scene.log(scene_update(stage, frame), log_time=t)
        self.tf.log(frame_transforms(frame), log_time=t)
        self.figures.log(figures(frame), log_time=t)

    def has_sinks(self):
        """Return True when something (an MCAP file, a subscribed client) takes any channel's messages."""
        return any(channel.has_sinks() for channel in (self.scene, self.tf, self.figures))

    def close(self):
        """Close the channels (a server's clients see them go)."""
        for channel in (self.scene, self.tf, self.figures):
            channel.close()
