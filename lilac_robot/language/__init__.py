"""Language: sentence encoder, exemplar index ("unnatural language processing"), alpha gates."""
