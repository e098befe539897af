#!/usr/bin/env python3
"""Per cell of the lowest rows (ASCII VTU): F = (I - grad u)^{-1} at the cell centre (bilinear u),
J = det(I - grad u) (reference/current area), F_xx, F_yy, the SVK Cauchy stress sigma_yy and the
sign of d sigma_yy / d F_yy (at fixed other entries): '+' stable, '-' past the limit point."""
import sys, xml.etree.ElementTree as ET, math
path = sys.argv[1]; nrows = int(sys.argv[2]); xmin, xmax = float(sys.argv[3]), float(sys.argv[4])
mu, lam = 1e4, 4e4
piece = ET.parse(path).getroot().find('.//Piece')
arr = lambda el: [float(t) for t in el.text.split()]
pts = arr(piece.find('Points/DataArray')); pts = [(pts[3*i], pts[3*i+1]) for i in range(len(pts)//3)]
pd = {d.get('Name'): (arr(d), int(d.get('NumberOfComponents', '1'))) for d in piece.find('PointData')}
u = [pd['u'][0][3*i:3*i+2] for i in range(len(pts))]
conn = [int(t) for t in piece.find('Cells/DataArray[@Name="connectivity"]').text.split()]
cells = [conn[4*c:4*c+4] for c in range(len(conn)//4)]
def svk(F):
    (a, b), (c, d) = F
    C = [[a*a+c*c, a*b+c*d], [a*b+c*d, b*b+d*d]]
    E = [[(C[0][0]-1)/2, C[0][1]/2], [C[1][0]/2, (C[1][1]-1)/2]]
    tr = E[0][0]+E[1][1]
    S = [[2*mu*E[i][j]+(lam*tr if i == j else 0) for j in range(2)] for i in range(2)]
    J = a*d-b*c
    FS = [[sum(F[i][k]*S[k][j] for k in range(2)) for j in range(2)] for i in range(2)]
    return [[sum(FS[i][k]*F[j][k] for k in range(2))/J for j in range(2)] for i in range(2)]
out = []
for c in cells:
    P = [pts[i] for i in c]
    x0, y0 = min(p[0] for p in P), min(p[1] for p in P); hx = max(p[0] for p in P)-x0; hy = max(p[1] for p in P)-y0
    if not (xmin-1e-9 <= x0 and x0+hx <= xmax+1e-9): continue
    # VTK order 0,1,3,2 of lexicographic (0,0),(1,0),(0,1),(1,1): written as ll, lr, ur, ul
    ll, lr, ur, ul = c
    g = [[0, 0], [0, 0]]
    for a in range(2):
        g[a][0] = ((u[lr][a]+u[ur][a])-(u[ll][a]+u[ul][a]))/(2*hx)
        g[a][1] = ((u[ul][a]+u[ur][a])-(u[ll][a]+u[lr][a]))/(2*hy)
    A = [[1-g[0][0], -g[0][1]], [-g[1][0], 1-g[1][1]]]
    Jr = A[0][0]*A[1][1]-A[0][1]*A[1][0]
    F = [[A[1][1]/Jr, -A[0][1]/Jr], [-A[1][0]/Jr, A[0][0]/Jr]]
    s = svk(F)[1][1]
    F2 = [row[:] for row in F]; F2[1][1] += 1e-4
    ds = (svk(F2)[1][1]-s)/1e-4
    xc, yc = x0+hx/2, y0+hy/2
    X = (xc-sum(u[i][0] for i in c)/4, yc-sum(u[i][1] for i in c)/4)
    ph = 'S' if math.hypot(*X) < 0.4 else 'F'
    out.append((y0, x0, f"[{x0:+.3f},{x0+hx:+.3f}] J={Jr:.3f} Fxx={F[0][0]:.3f} Fyy={F[1][1]:.3f} s_yy={s:+8.0f} {'+' if ds > 0 else '-'} {ph}"))
ys = sorted(set(round(o[0], 9) for o in out))[:nrows]
for y in ys:
    print(f"--- cells y in [{y:+.4f}, ...]")
    for o in sorted([o for o in out if abs(o[0]-y) < 1e-9]):
        print(o[2])
