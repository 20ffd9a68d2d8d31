import csv, math, sys
def load(p):
    return {(r['policy'], r['task'], r['trial']): r for r in csv.DictReader(open(p))}
a, b = load(sys.argv[1]), load(sys.argv[2])
def mcnemar(x, y):
    n = x + y
    if n == 0: return 1.0
    k = min(x, y)
    p = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n * 2
    return min(1.0, p)
print("| model | task | plain | perturbed | plain only | perturbed only | McNemar p |")
print("|---|---|---:|---:|---:|---:|---:|")
for m in ["baseline", "teacher", "student"]:
    for t in ["jar", "waffles", "egg", "all"]:
        keys = [k for k in a if k[0] == m and (t == "all" or k[1] == t)]
        sa = sum(a[k]['success'] == 'true' for k in keys)
        sb = sum(b[k]['success'] == 'true' for k in keys)
        x = sum(a[k]['success'] == 'true' and b[k]['success'] != 'true' for k in keys)
        y = sum(a[k]['success'] != 'true' and b[k]['success'] == 'true' for k in keys)
        print(f"| {m} | {t} | {sa}/{len(keys)} | {sb}/{len(keys)} | {x} | {y} | {mcnemar(x, y):.3f} |")
