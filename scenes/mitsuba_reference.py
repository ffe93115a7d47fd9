#!/usr/bin/env python3
"""Render a reference image of a pmsim scene with Mitsuba 3 (an independent renderer).

    python3 -m venv .venv && .venv/bin/pip install mitsuba numpy
    .venv/bin/python scenes/mitsuba_reference.py scenes/cornell/scene.toml \
        scenes/cornell/reference_64.exr --size 64 --spp 4096

The scene is translated material by material: Mitsuba's `obj` plugin ignores
`usemtl`, so each material's faces go to their own OBJ in a temporary folder.
  Kd            -> twosided(diffuse)
  Ke            -> area emitter (one-sided, on the (v1-v0)x(v2-v0) side, as in pmsim)
  illum 3 + Ks  -> twosided(conductor, material none, specular_reflectance Ks)
  illum 7 + Ni  -> dielectric(int_ior Ni, ext_ior 1)
  illum 2 + Ks  -> the modified Phong BRDF (Lafortune and Willems 1994), which
                   Mitsuba 3 lacks, written below as a Python BSDF plugin
                   (slow: a Python call per glossy interaction)
The integrator is Mitsuba's unidirectional path tracer with unbounded depth
(Russian roulette), a box pixel filter, and the scalar_rgb variant.
"""
import argparse
import math
import os
import sys
import tempfile
import tomllib


def parse_mtl(path):
    materials, current = {}, None
    with open(path) as f:
        for line in f:
            words = line.split()
            if not words or words[0].startswith("#"):
                continue
            if words[0] == "newmtl":
                current = " ".join(words[1:])
                materials[current] = {}
            elif current is not None:
                materials[current][words[0]] = [float(w) for w in words[1:]] if words[0] != "map_Kd" else words[1:]
    return materials


def parse_obj(path):
    """Returns positions, normals, mtllib paths and {material: [faces]} with
    faces as lists of (position index, normal index or None), 0-based."""
    folder = os.path.dirname(path)
    positions, normals, libs, faces = [], [], [], {}
    material = None
    with open(path) as f:
        for line in f:
            words = line.split()
            if not words:
                continue
            key = words[0]
            if key == "v":
                positions.append(tuple(float(w) for w in words[1:4]))
            elif key == "vn":
                normals.append(tuple(float(w) for w in words[1:4]))
            elif key == "mtllib":
                libs += [os.path.join(folder, w) for w in words[1:]]
            elif key == "usemtl":
                material = " ".join(words[1:])
            elif key == "f":
                face = []
                for w in words[1:]:
                    parts = w.split("/")
                    vi = int(parts[0])
                    vi = vi - 1 if vi > 0 else len(positions) + vi
                    ni = None
                    if len(parts) >= 3 and parts[2]:
                        ni = int(parts[2])
                        ni = ni - 1 if ni > 0 else len(normals) + ni
                    face.append((vi, ni))
                faces.setdefault(material, []).append(face)
    return positions, normals, libs, faces


def write_material_obj(path, positions, normals, faces):
    """One OBJ of fan-triangulated faces; vertex normals only if every face has them."""
    smooth = all(ni is not None for face in faces for _, ni in face)
    with open(path, "w") as f:
        for face in faces:
            for vi, ni in face:
                f.write("v %r %r %r\n" % positions[vi])
                if smooth:
                    f.write("vn %r %r %r\n" % normals[ni])
        base = 1
        for face in faces:
            n = len(face)
            for k in range(1, n - 1):
                ids = [base, base + k, base + k + 1]
                if smooth:
                    f.write("f " + " ".join(f"{i}//{i}" for i in ids) + "\n")
                else:
                    f.write("f " + " ".join(str(i) for i in ids) + "\n")
            base += n
    return smooth


def rgb(values):
    return {"type": "rgb", "value": [float(v) for v in values[:3]]}


def bsdf_of(name, m):
    illum = int(m.get("illum", [0])[0])
    if illum == 3:
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none",
                                              "specular_reflectance": rgb(m["Ks"])}}
    if illum == 7:
        return {"type": "dielectric", "int_ior": float(m["Ni"][0]), "ext_ior": 1.0}
    if illum == 2 and max(m.get("Ks", [0, 0, 0])) > 0:
        kd, ks = m.get("Kd", [0, 0, 0]), m["Ks"]
        props = {"type": "modified_phong", "ns": float(m.get("Ns", [1.0])[0])}
        for prefix, values in (("kd", kd), ("ks", ks)):
            for channel, v in zip("rgb", values):
                props[f"{prefix}_{channel}"] = float(v)
        return props
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": rgb(m.get("Kd", [0, 0, 0]))}}


def register_modified_phong(mi):
    """`Kd/pi + Ks (n+2)/(2 pi) cos^n(alpha)`, two-sided; sampled by lobe
    (diffuse with probability lum(Kd) / (lum(Kd) + lum(Ks)), else the cosine
    power lobe about the mirror direction)."""
    inv_pi = 1.0 / math.pi

    def lum(c):
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    class ModifiedPhong(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.kd = [props[f"kd_{c}"] for c in "rgb"]
            self.ks = [props[f"ks_{c}"] for c in "rgb"]
            self.n = props["ns"]
            total = lum(self.kd) + lum(self.ks)
            self.p_diffuse = lum(self.kd) / total if total > 0 else 1.0
            flags = (mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.GlossyReflection
                     | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide)
            self.m_components = [flags]
            self.m_flags = flags

        def _local(self, si, wo):
            wi = si.wi
            if wi.z < 0:  # two-sided: mirror both directions to the front
                return mi.Vector3f(wi.x, wi.y, -wi.z), mi.Vector3f(wo.x, wo.y, -wo.z)
            return wi, wo

        def _f_cos_pdf(self, wi, wo):
            if wi.z <= 0 or wo.z <= 0:
                return mi.Color3f(0.0), 0.0
            cos_a = max(0.0, -wi.x * wo.x - wi.y * wo.y + wi.z * wo.z)
            lobe = cos_a ** self.n
            spec = (self.n + 2) / (2 * math.pi) * lobe
            f = [self.kd[i] * inv_pi + self.ks[i] * spec for i in range(3)]
            pdf = (self.p_diffuse * wo.z * inv_pi
                   + (1 - self.p_diffuse) * (self.n + 1) / (2 * math.pi) * lobe)
            return mi.Color3f(f[0] * wo.z, f[1] * wo.z, f[2] * wo.z), pdf

        def eval(self, ctx, si, wo, active=True):
            return self._f_cos_pdf(*self._local(si, wo))[0]

        def pdf(self, ctx, si, wo, active=True):
            return self._f_cos_pdf(*self._local(si, wo))[1]

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._f_cos_pdf(*self._local(si, wo))

        def sample(self, ctx, si, sample1, sample2, active=True):
            flip = si.wi.z < 0
            wi = mi.Vector3f(si.wi.x, si.wi.y, -si.wi.z) if flip else si.wi
            bs = mi.BSDFSample3f()
            if sample1 < self.p_diffuse:
                wo = mi.warp.square_to_cosine_hemisphere(sample2)
            else:
                cos_a = sample2[0] ** (1.0 / (self.n + 1))
                sin_a = math.sqrt(max(0.0, 1 - cos_a * cos_a))
                phi = 2 * math.pi * sample2[1]
                r = mi.Vector3f(-wi.x, -wi.y, wi.z)
                frame = mi.Frame3f(r)
                wo = frame.to_world(mi.Vector3f(sin_a * math.cos(phi), sin_a * math.sin(phi), cos_a))
            value, pdf = self._f_cos_pdf(wi, wo)
            if pdf <= 0:
                return bs, mi.Color3f(0.0)
            bs.wo = mi.Vector3f(wo.x, wo.y, -wo.z) if flip else wo
            bs.pdf = pdf
            bs.eta = 1.0
            bs.sampled_type = int(mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = 0
            return bs, value / pdf

        def to_string(self):
            return "ModifiedPhong"

    mi.register_bsdf("modified_phong", lambda props: ModifiedPhong(props))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", help="scene.toml")
    ap.add_argument("output", help="output EXR")
    ap.add_argument("--size", type=int, default=64, help="image width and height (default 64)")
    ap.add_argument("--spp", type=int, default=4096, help="samples per pixel (default 4096)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    register_modified_phong(mi)

    with open(args.scene, "rb") as f:
        desc = tomllib.load(f)
    folder = os.path.dirname(os.path.abspath(args.scene))
    positions, normals, libs, faces = parse_obj(os.path.join(folder, desc["obj"]))
    materials = {}
    for lib in libs:
        materials.update(parse_mtl(lib))

    cam = desc["camera"]
    scene = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": -1},
        "sensor": {
            "type": "perspective",
            "fov": float(cam["fov_y_deg"]),
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=cam["position"], target=cam["look_at"], up=cam["up"]),
            "film": {"type": "hdrfilm", "width": args.size, "height": args.size,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": args.spp, "seed": args.seed},
        },
    }
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, mat_faces) in enumerate(sorted(faces.items())):
            m = materials[name]
            path = os.path.join(tmp, f"m{i}.obj")
            smooth = write_material_obj(path, positions, normals, mat_faces)
            shape = {"type": "obj", "filename": path, "face_normals": not smooth, "bsdf": bsdf_of(name, m)}
            if max(m.get("Ke", [0, 0, 0])) > 0:
                shape["emitter"] = {"type": "area", "radiance": rgb(m["Ke"])}
            scene[f"shape_{i}"] = shape
        loaded = mi.load_dict(scene)
        image = mi.render(loaded, spp=args.spp)
    mi.Bitmap(image).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32).write(args.output)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
