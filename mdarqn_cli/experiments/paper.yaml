# The paper's protocol (Qureshi et al., ICRA 2017; DESIGN.md section 4): 14 days, the real robot's steps
# per day (the authors' released histories), replay memory 3750, 10 x 2000 / 25 = 800 updates per stream
# per day, epsilon 1 -> 0.1 over 28,000 steps, failure penalty 0.1, both streams, augmentation on.
days: 14
seed: 0
precision: auto        # bf16 where the processor has bf16 matrix units, fp32 otherwise
agent:
  model: mdarqn
  attention: true
  streams: [gray, depth]
  fusion: sum
  q_head_relu: true
  loss_steps: all
learn:
  gamma: 0.99
  lr: 0.00025
  replay_capacity: 3750
  mini_buffer: 2000
  passes: 10
  minibatch: 25
  checkpoint_every: 100
policy:
  epsilon_start: 1.0
  epsilon_end: 0.1
  anneal_steps: 28000
augment:
  enabled: true
reward:
  failure_penalty: 0.1
collect:
  steps_per_day: [2009, 2009, 620, 2009, 2009, 809, 583, 1105, 100, 422, 192, 46, 1009, 1009]
  episode_steps: 50
  workers: 2           # rendering processes (the log is byte-identical for any count); 2,009 steps in ~1 min here
evaluate:
  test_steps: 560
  live_steps: 200
  overlays: 8
