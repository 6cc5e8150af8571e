# A ground team that carries mesh radios: the paper's classic-boids scenario (scenarios/paper_boids.yaml,
# every other key as there) flown by swarm-ga, with the team's radios forwarding the UAVs' broadcasts
# as an 802.11s-class mesh does, costed: flooded hop by hop through the radios within L, airtime per
# neighbourhood within the bandwidth, a latency and a loss per hop (docs/MODEL.md "Ground relay";
# measured against no relay and the free relay in docs/RESULTS.md "The ground relay, costed").
name: mesh_team_boids
seed: 1
steps: 22000            # the paper's run length
dt_s: 1.0               # one step = 1 s, so the speed gene [0, 5] is m/s
field_size_m: 1000.0    # 1000 x 1000 units = metres
engine: inprocess

ground:
  n_agents: 100
  model: boids
  # vision: cohesion/alignment over agents within v_d = 30 m (the paper's text);
  # global: over all other boids (Parker's pseudocode, where the 0.01/0.125/1 weights come from).
  neighbourhood: vision
  vision_distance_m: 30.0
  vision_angle_deg: 360.0
  cohesion_weight: 0.01
  alignment_weight: 0.125
  separation_weight: 1.0
  safe_distance_m: 10.0       # SD_G (paper: unspecified)
  max_speed_m_s: 1.0          # ground speed limit (paper: unspecified)
  random_walk_turn_deg: 30.0  # unused by boids

uav:
  n_uavs: 4
  radio_range_m: 300.0
  initial_square_m: 300.0     # 300 x 300 square at the field centre
  mobility: kinematic         # the paper's P(t) = P(t-1) + V(t)
  altitude_m: 10.0

planner:
  kind: swarm-ga              # the decentralized planner that uses what the relay brings (docs/MODEL.md)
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
  ground_link_range_m: 30.0   # ground-ground links (paper: unspecified; = v_d); also the mesh's hop range

sitl:
  radio:
    ground_relay: true        # the ground radios forward the UAVs' broadcasts
    ground_mesh:
      model: flood            # costed (free: the idealisation, no airtime, same step)
      bandwidth_bytes_s: 375000.0  # per radio's channel: 6 Mbit/s OFDM basic rate, ~half after MAC overhead
      hop_latency_s: 0.005    # store and forward per hop
      hop_loss: 0.05          # group-addressed 802.11 frames are neither acknowledged nor retried
      max_hops: 31            # Linux mac80211's default mesh TTL

output:
  record_stride: 1
  plots: true
