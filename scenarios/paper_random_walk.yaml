# The paper's random-walk scenario (Leu & Tang, Table "scenarios": separation only, cohesion and alignment N/A).
# Every key has the paper's value, or a documented choice where the paper is silent (docs/MODEL.md).
name: paper_random_walk
seed: 1
steps: 22000            # the paper's run length
dt_s: 1.0               # one step = 1 s, so the speed gene [0, 5] is m/s
field_size_m: 1000.0    # 1000 x 1000 units = metres
engine: inprocess

ground:
  n_agents: 100
  model: random_walk
  # vision: cohesion/alignment over agents within v_d = 30 m (the paper's text);
  # global: over all other boids (Parker's pseudocode, where the 0.01/0.125/1 weights come from).
  neighbourhood: vision
  vision_distance_m: 30.0
  vision_angle_deg: 360.0
  cohesion_weight: 0.0        # N/A for random walk (unused by the model)
  alignment_weight: 0.0       # N/A for random walk (unused by the model)
  separation_weight: 1.0
  safe_distance_m: 10.0       # SD_G (paper: unspecified)
  max_speed_m_s: 1.0          # ground speed limit (paper: unspecified)
  random_walk_turn_deg: 30.0  # heading change per step, U(-30, 30) degrees

uav:
  n_uavs: 4
  radio_range_m: 300.0
  initial_square_m: 300.0     # 300 x 300 square at the field centre
  mobility: kinematic         # the paper's P(t) = P(t-1) + V(t)
  altitude_m: 10.0

planner:
  kind: paper-ga              # paper-ga (the paper, literal) | static (hold the square) | relay (survnet's)
  ga:
    population: 50
    window_steps: 10          # t' (paper: unspecified)
    tournament_size: 3
    elite: 1
    crossover_prob: 0.9
    mutation_prob: 0.1667
    mutation_sigma: 0.1       # fraction of each gene's range
    fitness: paper            # paper: N + sum |N_i| as written | distinct: each agent once
    predict: true             # the N_G(t + t') term
    uav_safe_distance_m: 30.0 # SD_A
    bounds:                   # s, W_GA, W_GC, W_AA, W_AC, W_AS
      - [0.0, 5.0]
      - [0.0, 0.5]
      - [0.0, 0.5]
      - [0.0, 0.5]
      - [0.0, 0.5]
      - [0.5, 2.0]
  relay:                      # survnet's own planner (planner/relay.py, docs/MODEL.md)
    speeds_m_s: [1.0, 2.5, 5.0]
    n_headings: 16
    horizon_s: 5.0
    link_margin_m: 15.0
    link_weight: 1.0
    slack_weight: 0.05
    min_gain: 0.0

network:
  ground_link_range_m: 30.0   # ground-ground links (paper: unspecified; = v_d)

output:
  record_stride: 1
  plots: true
