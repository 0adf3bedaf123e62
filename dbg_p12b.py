import numpy as np, time, os, socket
from tests.bench.run_all import pin_one_core
pin_one_core()
from appliance.execution.settings import CanopenSettings
from appliance.execution.driver import Motion, MotionState
from appliance.execution.poses import TOOL_DOWN, Pose
from drivers.cobots.canopen.driver import CanopenCobot
from drivers.cobots.canopen.twins import ensure_twin, stop_twins
with socket.socket() as s:
    s.bind(("127.0.0.1", 0)); port = s.getsockname()[1]
settings = CanopenSettings(interface="socketcand", port=port, heartbeat_ms=100)
aff = os.sched_getaffinity(0); os.sched_setaffinity(0, set(range(os.cpu_count())))
ensure_twin(settings, 1, speed_mps=50.0); os.sched_setaffinity(0, aff)
d = CanopenCobot("bench", 1, settings); d.connect(10.0)
targets = [Pose(0.5, 0.0, 0.3, TOOL_DOWN, frame="bench"), Pose(0.5, 0.01, 0.3, TOOL_DOWN, frame="bench")]
out, back, start = [], [], []
for i in range(400):
    t = time.time(); p = time.perf_counter()
    h = d.start(Motion("move", "bench", targets[i % 2]))
    sent = time.perf_counter()
    run = d.motions[h]
    while run.acked is None and run.state is MotionState.RUNNING:
        d.poll(h); time.sleep(0.0001)
    te = time.time()
    ts = d.node.tpdo[1].timestamp
    start.append((sent - p)*1000); out.append((ts - t)*1000); back.append((te - ts)*1000)
    while d.poll(h).state is MotionState.RUNNING: time.sleep(0.0005)
d.close(); stop_twins(settings)
for name, a in (("start() call", start), ("to twin and back to bridge", out), ("bridge->box->poll", back)):
    print(name, "p50 %.2f p90 %.2f p99 %.2f" % tuple(np.percentile(a, [50, 90, 99])))
