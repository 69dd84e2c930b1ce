"""The VMC protocol (OSC over UDP, Unity's HumanBodyBones): bone tables, frames to samples, receiving and sending."""
