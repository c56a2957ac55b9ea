"""Render one snapshot exported by ``demrun export`` to a PNG, headless, with VTK (the
library ParaView is built on): the clasts' pebbles as spheres coloured by clast, the
clast-clast contact forces as lines (coloured by magnitude), the membrane's back half as
a translucent surface.

    pip install vtk
    demrun export runs/triaxial/03_protocol.params.confining_pressure=1.0e5 --out runs/export
    python docs/render_export.py runs/export 0000266200 docs/triaxial_render.png

The arguments: the export folder, the snapshot's step (10 digits, as in the file names)
and the PNG to write.  The same files open in ParaView (File > Open > pebbles.pvd, a
Glyph filter: sphere, scale by ``radius``) and OVITO (the .vtu series).
"""

from __future__ import annotations

import glob
import os
import sys

import vtk


def _reader(path: str):
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def main(folder: str, step: str, out: str) -> None:
    ren = vtk.vtkRenderer()
    ren.SetBackground(1.0, 1.0, 1.0)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(900, 1000)

    peb = _reader(f"{folder}/pebbles_{step}.vtu")
    clasts = vtk.vtkThreshold()  # group 0: the clasts (the membrane is drawn as a surface)
    clasts.SetInputData(peb)
    clasts.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "group")
    clasts.SetLowerThreshold(-0.5)
    clasts.SetUpperThreshold(0.5)
    clasts.Update()
    pts = vtk.vtkGeometryFilter()
    pts.SetInputConnection(clasts.GetOutputPort())
    pts.Update()
    poly = pts.GetOutput()
    poly.GetPointData().SetActiveScalars("radius")
    sphere = vtk.vtkSphereSource()
    sphere.SetThetaResolution(16)
    sphere.SetPhiResolution(12)
    glyph = vtk.vtkGlyph3D()
    glyph.SetInputData(poly)
    glyph.SetSourceConnection(sphere.GetOutputPort())
    glyph.SetScaleModeToScaleByScalar()
    glyph.SetScaleFactor(2.0)  # the source's radius is 0.5
    glyph.Update()
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputConnection(glyph.GetOutputPort())
    mapper.SetScalarModeToUsePointFieldData()
    mapper.SelectColorArray("body")
    mapper.SetScalarRange(poly.GetPointData().GetArray("body").GetRange())
    lut = vtk.vtkLookupTable()
    lut.SetNumberOfTableValues(256)
    lut.SetHueRange(0.0, 0.85)
    lut.SetSaturationRange(0.35, 0.35)
    lut.Build()
    mapper.SetLookupTable(lut)
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetOpacity(0.55)
    ren.AddActor(actor)

    cf = f"{folder}/contacts_{step}.vtu"
    if os.path.exists(cf):
        c = _reader(cf)
        for name in ("group_i", "group_j"):  # the clast-clast contacts (both in group 0)
            t = vtk.vtkThreshold()
            t.SetInputData(c)
            t.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_CELLS, name)
            t.SetLowerThreshold(-0.5)
            t.SetUpperThreshold(0.5)
            t.Update()
            c = t.GetOutput()
        cm = vtk.vtkDataSetMapper()
        cm.SetInputData(c)
        cm.SetScalarModeToUseCellFieldData()
        cm.SelectColorArray("force_magnitude")
        lo, hi = c.GetCellData().GetArray("force_magnitude").GetRange()
        cm.SetScalarRange(lo, 0.5 * hi)
        ca = vtk.vtkActor()
        ca.SetMapper(cm)
        ca.GetProperty().SetLineWidth(4)
        ren.AddActor(ca)

    for sf in glob.glob(f"{folder}/surface_*_{step}.vtu"):
        plane = vtk.vtkPlane()
        plane.SetNormal(0.0, 1.0, 0.0)  # keep the back half (y > 0)
        clip = vtk.vtkClipDataSet()
        clip.SetInputData(_reader(sf))
        clip.SetClipFunction(plane)
        sm = vtk.vtkDataSetMapper()
        sm.SetInputConnection(clip.GetOutputPort())
        sm.ScalarVisibilityOff()
        sa = vtk.vtkActor()
        sa.SetMapper(sm)
        sa.GetProperty().SetColor(0.55, 0.55, 0.6)
        sa.GetProperty().SetOpacity(0.5)
        ren.AddActor(sa)

    cam = ren.GetActiveCamera()
    cam.SetFocalPoint(0.0, 0.0, 0.0)
    cam.SetPosition(0.0, -1.0, 0.15)
    cam.SetViewUp(0.0, 0.0, 1.0)
    ren.ResetCamera()
    cam.Zoom(1.35)
    win.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    png = vtk.vtkPNGWriter()
    png.SetFileName(out)
    png.SetInputConnection(grab.GetOutputPort())
    png.Write()
    print(f"written: {out}")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
