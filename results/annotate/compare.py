import json, sys
from mcap.reader import make_reader
def ann(path):
    out = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if schema and schema.name == "mpf.TrialAnnotation.v1":
                a = json.loads(message.data); out[a["trial"]] = a
    return out
truth, found = ann(sys.argv[1]), ann(sys.argv[2])
n = len(truth); hit = 0; ok50 = 0; labels = 0; ds=[]; dc=[]
for k, t in truth.items():
    a = found.get(k)
    if not a: continue
    hit += 1
    s = (a["reach_start_ns"] - t["reach_start_ns"]) / 1e6; c = (a["contact_ns"] - t["contact_ns"]) / 1e6
    ds.append(s); dc.append(c)
    ok50 += abs(s) <= 50 and abs(c) <= 50
    labels += (a["object_id"], a["preshape"], a["subject"]) == (t["object_id"], t["preshape"], t["subject"])
ds.sort(); dc.sort()
med = lambda v: v[len(v)//2] if v else float('nan')
print(f"found {hit}/{n} ({100*hit/n:.1f}%), start&contact within 50 ms {ok50}/{hit} ({100*ok50/max(hit,1):.1f}%), labels right {labels}/{hit}")
print(f"start error ms median {med(ds):.0f} [p5 {ds[len(ds)//20]:.0f}, p95 {ds[len(ds)*19//20]:.0f}]; contact error median {med(dc):.0f} [p5 {dc[len(dc)//20]:.0f}, p95 {dc[len(dc)*19//20]:.0f}]")
