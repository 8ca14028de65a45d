#version 450
// crl-bench "lambert" camera shader pack (fragment stage), see crl_bench/scenes/shading.py.
// colour = albedo * (ambient + sum over point lights of emission * max(N.L, 0) / (pi d^2)
//                   + sum over directional lights of emission * max(N.L, 0) / pi), encoded with gamma 2.2.
// This is the diffuse term of SAPIEN's "minimal" pack without its specular and environment terms,
// which crl-bench's rough (0.9), low-specular (0.1), dielectric materials barely show; no discard,
// so the rasteriser can reject hidden fragments before shading them.
layout (constant_id = 0) const int NUM_DIRECTIONAL_LIGHTS = 0;
layout (constant_id = 2) const int NUM_POINT_LIGHTS = 0;

layout(set = 2, binding = 0) uniform MaterialBuffer {
  vec4 emission;
  vec4 baseColor;
  float fresnel;
  float roughness;
  float metallic;
  float transmission;
  float ior;
  float transmissionRoughness;
  int textureMask;
  int padding1;
  vec4 textureTransforms[6];
} materialBuffer;

layout(set = 2, binding = 1) uniform sampler2D colorTexture;

struct PointLight {
  vec4 position;
  vec4 emission;
};
struct DirectionalLight {
  vec4 direction;
  vec4 emission;
};
struct SpotLight {
  vec4 position;
  vec4 direction;
  vec4 emission;
};

layout(set = 3, binding = 0) uniform SceneBuffer {
  vec4 ambientLight;
  PointLight pointLights[10];
  DirectionalLight directionalLights[3];
  SpotLight spotLights[10];
  SpotLight texturedLights[1];
} sceneBuffer;

layout(location = 0) in vec3 inWorldPos;
layout(location = 1) in vec2 inUV;
layout(location = 2) in vec3 inWorldNormal;

layout(location = 0) out vec4 outColor;

// A house drawn as one mesh samples a texture atlas (crl_bench/scenes/build.py: atlas_shape): its
// material says so with ior = -stride, and each vertex's UV is repeat + stride * (column, row).
const float ATLAS_CELL = 64.0;  // build.ATLAS_CELL
const float ATLAS_PAD = 8.0;    // build.ATLAS_PAD

vec4 atlasAlbedo(float stride) {
  vec2 cell = floor(inUV / stride);
  vec2 local = inUV - cell * stride;                  // continuous within a group: derivatives for mip levels
  vec2 size = vec2(textureSize(colorTexture, 0));
  vec2 scale = vec2(ATLAS_CELL) / size;
  vec2 uv = (cell * (ATLAS_CELL + 2.0 * ATLAS_PAD) + ATLAS_PAD) / size + fract(local) * scale;
  return textureGrad(colorTexture, uv, dFdx(local) * scale, dFdy(local) * scale);
}

void main() {
  vec4 albedo = materialBuffer.baseColor;
  if ((materialBuffer.textureMask & 1) != 0) {
    if (materialBuffer.ior < 0.0) {
      albedo = atlasAlbedo(-materialBuffer.ior);
    } else {
      albedo = texture(colorTexture, inUV * materialBuffer.textureTransforms[0].zw + materialBuffer.textureTransforms[0].xy);
    }
  }
  vec3 n = normalize(inWorldNormal);
  vec3 light = sceneBuffer.ambientLight.rgb;
  for (int i = 0; i < NUM_POINT_LIGHTS; ++i) {
    vec3 l = sceneBuffer.pointLights[i].position.xyz - inWorldPos;
    float d2 = max(dot(l, l), 1e-8);
    light += sceneBuffer.pointLights[i].emission.rgb * (max(dot(n, l), 0.0) * inversesqrt(d2) / (3.141592653589793 * d2));
  }
  for (int i = 0; i < NUM_DIRECTIONAL_LIGHTS; ++i) {
    light += sceneBuffer.directionalLights[i].emission.rgb * max(dot(n, -sceneBuffer.directionalLights[i].direction.xyz), 0.0) / 3.141592653589793;
  }
  outColor = vec4(clamp(pow(albedo.rgb * light, vec3(1 / 2.2)), vec3(0), vec3(1)), 1);
}
