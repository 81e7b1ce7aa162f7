"""docs/attributes/frame_stages.png: the per-stage medians of `bench_attributes_features.py --threads 2
--repeats 40`, round 3 of the seventh pass (AOM_NUMBA=1 and 0 in the same run; docs/attributes/RESULTS.md,
"Compiled CPU kernels") beside the third pass; the figures are copied from those runs' output."""
import matplotlib; matplotlib.use('Agg')
import matplotlib.pyplot as plt, numpy as np
stages=['grid','LAB','texton (MR8)','HOG','quantise','histograms','scores']
kern=[2.5,1.8,4.4,11.6,18.4,0.9,0.3]
torch_=[2.4,1.7,15.2,27.6,28.9,3.7,0.3]
third=[2.9,1.7,13.9,24.5,25.3,4.4,0.3]
fig,ax=plt.subplots(figsize=(8.5,3.9))
labels=['third pass\n(PyTorch ops, 2026-12-17)','PyTorch ops only\n(AOM_NUMBA=0, same run)','compiled kernels\n(default, same run)']
data=[third,torch_,kern]
walls=[75.1,83.6,42.4]
colors=plt.cm.tab10(np.arange(len(stages)))
for i,row in enumerate(data):
    left=0
    for j,v in enumerate(row):
        ax.barh(i,v,left=left,color=colors[j],edgecolor='white',label=stages[j] if i==0 else None)
        if v>=3: ax.text(left+v/2,i,f'{v:.1f}',ha='center',va='center',fontsize=8,color='white')
        left+=v
    ax.text(left+0.8,i,f'stages {sum(row):.0f} ms\nwall {walls[i]:.1f} ms',va='center',fontsize=8)
ax.axvline(60,color='k',ls='--',lw=1); ax.text(60.5,-0.55,'goal 60 ms (wall)',fontsize=8)
ax.set_yticks(range(3)); ax.set_yticklabels(labels,fontsize=8)
ax.set_xlabel('ms per 640x480 frame, 5 boxes, 2 CPU threads (stage medians)')
ax.set_xlim(0,100); ax.legend(ncol=7,fontsize=7,loc='upper center',bbox_to_anchor=(0.5,-0.22),frameon=False)
ax.set_title('Attribute features per frame: stages (bench_attributes_features.py, round 3)',fontsize=9)
fig.tight_layout(); fig.savefig(__import__('pathlib').Path(__file__).with_name('frame_stages.png'),dpi=130)
