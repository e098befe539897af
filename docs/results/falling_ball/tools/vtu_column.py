#!/usr/bin/env python3
"""Column x = x0 of an ASCII VTU: y, p, v_y, u_y, reference X_y, local stretch dy/dX_y."""
import sys, xml.etree.ElementTree as ET, math
path, x0 = sys.argv[1], float(sys.argv[2]); ymax = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
piece = ET.parse(path).getroot().find('.//Piece')
arr = lambda el: [float(t) for t in el.text.split()]
pts = arr(piece.find('Points/DataArray')); pts = [(pts[3*i], pts[3*i+1]) for i in range(len(pts)//3)]
pd = {d.get('Name'): (arr(d), int(d.get('NumberOfComponents', '1'))) for d in piece.find('PointData')}
val = lambda n, i: pd[n][0][pd[n][1]*i:pd[n][1]*i+pd[n][1]]
col = sorted([i for i, p in enumerate(pts) if abs(p[0]-x0) < 1e-9 and p[1] <= ymax], key=lambda i: pts[i][1])
prev = None
for i in col:
    y = pts[i][1]; u = val('u', i); X = (pts[i][0]-u[0], y-u[1]); r = math.hypot(*X)
    s = '' if prev is None else f"stretch dy/dX_y = {(y-prev[0])/(X[1]-prev[1]):.3f}"
    print(f"y={y:+.4f} p={val('p', i)[0]:+9.1f} vy={val('v', i)[1]:+.4f} uy={u[1]:+.4f} X=({X[0]:+.4f},{X[1]:+.4f}) |X|={r:.4f} {'S' if r < 0.4 else 'F'} {s}")
    prev = (y, X[1])
