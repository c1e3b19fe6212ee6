// Keyboard fallback for the foot pedal: the same keys as spd_vr._pedal.PedalKeys (checked by a test).
export const PEDAL_KEYS = {
  checkpoint: ['1', 'c'],
  pause: ['2', 'p', ' '],
  revert: ['3', 'r'],
  skip: ['s'],
  done: ['d'],
};

export function keyToAction(key) {
  for (const [action, keys] of Object.entries(PEDAL_KEYS)) if (keys.includes(key)) return action;
  return null;
}
