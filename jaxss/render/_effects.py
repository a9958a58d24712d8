"""The effects a scene calls for, derived from the scene: the static half of what `jax.jit` compiles.

This module owns SPEC section 2: which shadow rays, reflection and refraction levels and texture lookups the
program contains is decided here from the scene's materials and lights, never chosen by hand. `Effects` is
static (hashable); everything numeric about the scene is traced (`jaxss.render.DeviceScene`).
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxss.scene import LightKind, MaterialKind, Scene, TextureKind


@dataclass(frozen=True)
class Effects:
    """What a scene calls for; static for `jax.jit` (part of the compiled program).

    shadows:     per light, whether it casts shadows (a shadow-ray query per True entry)
    shadow_paths: per light, how its shadow rays are traced: "light_tiles" (point lights: coherent bundles
                 through the cells of a cube around the light), "sun_tiles" (directional lights: parallel
                 bundles through a grid across the light) or "none" (no shadow rays); `TraceConfig.shadow_bvh`
                 sends them all through the BVH any-hit query instead (the reference)
    reflection:  some material reflects (mirror, glass, or phong with reflectance > 0)
    refraction:  some material is glass
    depth:       secondary-ray levels traced: the scene's max_depth if it reflects or refracts, else 0
    textures:    some material has a texture (texture lookups are compiled in)
    image_textures: some texture is an image
    lit:         some material is lit (not unlit) and the scene has lights
    """

    n_lights: int
    shadows: tuple[bool, ...]
    reflection: bool
    refraction: bool
    depth: int
    textures: bool
    image_textures: bool
    lit: bool
    shadow_paths: tuple[str, ...]

    @property
    def any_shadows(self) -> bool:
        """Whether any light casts shadows (the program holds a shadow-ray query)."""
        return any(self.shadows)

    @property
    def secondary(self) -> bool:
        """Whether the program traces secondary (reflection or refraction) rays."""
        return self.depth > 0

    def record(self) -> dict:
        """The effects as a JSON-ready dict, for render records and reports."""
        return {
            "shadows": list(self.shadows),
            "shadow_paths": list(self.shadow_paths),
            "reflection": self.reflection,
            "refraction": self.refraction,
            "depth": self.depth,
            "textures": self.textures,
            "image_textures": self.image_textures,
            "lit": self.lit,
        }


def derive_effects(scene: Scene) -> Effects:
    """The effects `scene` calls for (SPEC section 2): only these are compiled and run.

    Shadow rays only for lights that cast shadows onto lit materials, towards point lights through the light's
    cube of cells, towards directional lights through the BVH; reflection and refraction levels only if
    some material reflects or refracts, up to the scene's `max_depth`; texture lookups only for textured
    materials.

    Args:
        scene: the host scene.

    Returns:
        The static `Effects` (hashable: part of every compiled program's key).
    """
    mats = [o.material for o in scene.objects]
    reflect = any(m.reflects for m in mats)
    refract = any(m.refracts for m in mats)
    lit = any(m.code is not MaterialKind.UNLIT for m in mats) and len(scene.lights) > 0
    shadows = tuple(bool(light.shadows) and lit for light in scene.lights)
    paths = tuple(
        ("light_tiles" if light.code is LightKind.POINT else "sun_tiles") if cast else "none"
        for light, cast in zip(scene.lights, shadows, strict=True)
    )
    return Effects(
        n_lights=len(scene.lights),
        shadows=shadows,
        reflection=reflect,
        refraction=refract,
        depth=scene.max_depth if (reflect or refract) else 0,
        textures=any(m.texture is not None for m in mats),
        image_textures=any(m.texture is not None and m.texture.code is TextureKind.IMAGE for m in mats),
        lit=lit,
        shadow_paths=paths,
    )
