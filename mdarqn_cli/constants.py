"""Constants of the experiment (paper section IV, V; DESIGN.md section 4-5)."""

from __future__ import annotations

#: The four social actions, in the order of the network's outputs and the logs (paper V-A).
ACTIONS: tuple[str, ...] = ("wait", "look", "wave", "handshake")
WAIT, LOOK, WAVE, HANDSHAKE = 0, 1, 2, 3
#: The actions `learn.gesture_cost` charges (a named deviation; `agent.learner.learning_reward`).
GESTURES: tuple[int, ...] = (LOOK, WAVE)
#: The paper's letters for them (Fig. 3): W wait, L look, H wave (hand), S handshake (shake).
ACTION_LETTERS: tuple[str, ...] = ("W", "L", "H", "S")
ACTION_LEGEND = "W = wait, L = look towards the human, H = wave hand, S = handshake (the paper's letters)"
N_ACTIONS = len(ACTIONS)

#: Frames per state: the 8 most recent frames of each modality (paper IV).
FRAMES = 8
#: Camera frame size, rows x columns (320x240 images).
HEIGHT, WIDTH = 240, 320
#: Network input: a 198x198 crop of the frame (paper IV).
CROP = 198
#: Trunk output grid: L = 7 x 7 = 49 feature vectors a_l of D = 256 (eq. 6).
GRID = 7
MODALITIES: tuple[str, ...] = ("gray", "depth")
#: Depth values are millimetres, 0 = no reading.
DEFAULT_DEPTH_MAX_MM = 4000

#: Where an n-step return stops besides the day's or episode's end (`learn.n_step_cut`): "none", or "exploratory",
#: before the first later step whose logged action was exploratory (Watkins's cut; `ReplayMemory.n_step`).
N_STEP_CUTS: tuple[str, ...] = ("none", "exploratory")
#: `learn.lr_schedule`: "constant", the paper's fixed learning rate, or "cosine", a named deviation (README "The
#: day's last updates pick its gestures"): within each day the rate falls as half a cosine from `learn.lr` to 0.
LR_SCHEDULES: tuple[str, ...] = ("constant", "cosine")
