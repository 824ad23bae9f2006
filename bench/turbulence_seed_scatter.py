"""The Dryden test record (tests/sim/test_turbulence.py: 20,000 s at 100 Hz) over 50 seeds:
variance / sigma^2 and the worst octave-band PSD error per seed, the figures docs/flight_computer.md quotes.
Run: python bench/turbulence_seed_scatter.py (about 2 minutes)."""
import itertools, numpy as np, scipy.signal
from planquad.sim.turbulence import Dryden
S={"intensity": (1.0, 0.8), "scale_lengths": (2.0, 1.0), "airspeed": 20.0, "sample_time": 0.01}
n=2_000_000; fs=100; NP=8192
var=[]; bandmax=[]
for seed in range(50):
    d=Dryden(seed=seed, **S); v=d.grid(n)
    var.append(v.var(0)/np.square(d.intensities()))
    f,p=scipy.signal.welch(v,fs=fs,window="hann",nperseg=NP,axis=0)
    al=sum(d.psd(np.abs(f+k*fs)) for k in range(-200,201)); low=8*fs/NP
    edges=low*2.0**np.arange(40); edges=np.append(edges[edges<0.45*fs],0.45*fs)
    e=np.array([p[(f>=a)&(f<b)].mean(0)/al[(f>=a)&(f<b)].mean(0)-1 for a,b in itertools.pairwise(edges)])
    bandmax.append(np.abs(e).max(0))
    print(seed, var[-1], bandmax[-1], flush=True)
var=np.array(var); bm=np.array(bandmax)
print("variance mean", var.mean(0), "2.5%", np.percentile(var,2.5,0), "97.5%", np.percentile(var,97.5,0), "sd", var.std(0))
print("band max err mean", bm.mean(0), "95%", np.percentile(bm,95,0), "max", bm.max(0))
