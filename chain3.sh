export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 1-6 --steps 22000 --scenario boids --link 30 --tag B --set planner.swarm.search.w_split=2 --set planner.swarm.search.w_stretch=0.02 --set planner.swarm.rejoin=true --set planner.swarm.search.split_bridged=true
