"""The one voice loop of every driver: audio in -> voice activity -> end of turn -> recognizer
-> the dialogue manager -> the agent's voice.

- `sources`: what the loop reads (`AudioSource`: a microphone, a `Recording`);
- `turns`: `Ear`, the one turn-taking (resampling, voice activity, end of turn, echo gate,
  barge-in listener), fed by the loop from its source or by a driver that pushes audio;
- `output`: where the agent's voice plays (`Player`: a device, or silent);
- `hearing`: which recognizer hears a reply, in the dialogue's context, and how sure it is;
- `loop`: `VoiceLoop`, half-duplex speaking and listening, pulled or pushed audio;
- `dispatch`: actions carried out by type (`Dispatcher`) and the synchronous `drive`;
- `events`: what the loop reports (listening, heard, barged in...).

The drivers (tui app, drivers/live.py, drivers/script.py) use it; the dialogue knows none of it.
"""
