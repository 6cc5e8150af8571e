set -x
export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 1-6 --steps 22000 --scenario boids --link 30 --tag old
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 1-6 --steps 22000 --scenario boids --link 30 --tag split5m20 --set planner.swarm.search.w_split=5 --set planner.swarm.search.split_margin_m=20
