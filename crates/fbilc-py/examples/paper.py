"""Fig. 5 of the paper from Python: RMSE per trial of NOILC on the DC motor (5.3)."""
import matplotlib.pyplot as plt
import numpy as np

import fbilc

plant = fbilc.ss([[0.8187, 0, 0], [0.4526, 0.9975, 0], [0.0023, 0.01, 1.0]],
                 [0, 0.0197, 0.0211], [0, 0, 1.0], 0.0, dt=0.01)          # (5.3)
loop = fbilc.ClosedLoop(plant, fbilc.Pid(0.2, 0.1, 0.05, 0.01))          # initial PID
t = np.arange(1001) * 0.01
learner = fbilc.Noilc(loop, 1.25 * t * (10 - t), Q=1.0, R=0.1, S=0.01)  # (3.1)
res = fbilc.run_ilc(learner, loop, trials=20)                            # Algorithm 1
print("RMSE after 20 trials:", res["rmse"][20])                         # 0.012618
plt.semilogy(res["rmse"], "o-")
plt.xlabel("trial k"); plt.ylabel("RMSE"); plt.title("Fig. 5: NOILC on the DC motor")
plt.savefig("fig5.png")
