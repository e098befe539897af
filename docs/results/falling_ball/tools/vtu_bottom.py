#!/usr/bin/env python3
"""Print p, v, u, and whether x-u is in the reference ball, on the lowest node rows, from an ASCII VTU."""
import sys, xml.etree.ElementTree as ET, math
path = sys.argv[1]; nrows = int(sys.argv[2]) if len(sys.argv) > 2 else 3
xmin, xmax = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) > 4 else (-0.5, 0.5)
root = ET.parse(path).getroot()
piece = root.find('.//Piece')
def arr(el):
    return [float(t) for t in el.text.split()]
pts = arr(piece.find('Points/DataArray'))
pts = [(pts[3*i], pts[3*i+1]) for i in range(len(pts)//3)]
pd = {d.get('Name'): (arr(d), int(d.get('NumberOfComponents', '1'))) for d in piece.find('PointData')}
def val(name, i):
    a, n = pd[name]
    return a[n*i:n*i+n]
ys = sorted(set(round(p[1], 9) for p in pts))
R, C = 0.4, (0.0, 0.0)
for y in ys[:nrows]:
    print(f"--- y = {y:+.5f}")
    row = sorted([i for i, p in enumerate(pts) if abs(p[1]-y) < 1e-9 and xmin-1e-9 <= p[0] <= xmax+1e-9], key=lambda i: pts[i][0])
    for i in row:
        x = pts[i]; p = val('p', i)[0]; v = val('v', i); u = val('u', i)
        X = (x[0]-u[0], x[1]-u[1]); r = math.hypot(*X)
        print(f"x={x[0]:+.4f} p={p:+10.1f} vx={v[0]:+.4f} vy={v[1]:+.4f} ux={u[0]:+.4f} uy={u[1]:+.4f} |X|={r:.4f} {'S' if r < R else 'F'}")
